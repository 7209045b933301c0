"""Your own controller: the shipped example flies the tests, and every mistake in a file
is one message naming the file and what is wrong."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.control import build_controller
from uotcs_core.experiments.studio.run import controller_of, run_test
from uotcs_core.experiments.studio.user import ControllerFileError, UserSpec, load_user_spec
from uotcs_core.model.limits import Saturation

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_controller.py"


@pytest.mark.parametrize("test", ["step_m30_0", "verification", "disturbance", "step_m15_20"])
def test_the_example_controller_passes_its_tests(test):
    run = run_test(test, f"{EXAMPLE}:MyController")
    assert run.passed, run.lines()
    assert run.label == "my_controller.py:MyController"


def test_the_example_is_the_law_its_docstring_says():
    spec = load_user_spec(f"{EXAMPLE}:MyController")
    params = Params()
    c = spec.build(params, Saturation(f_max=0.5))
    c.reset()
    x = np.array([0.0, math.radians(-4.0), math.radians(1.0), 0.0, 0.1, -0.2])
    Ff, Fb = c.update(0.0, x, np.array([math.nan, 0.0, 0.0]))
    cls = spec.cls
    from uotcs_core.model.equilibrium import trim_thrust

    coll = trim_thrust(params, 0.0) + cls.kp * math.radians(4.0) + cls.ki * math.radians(4.0) * 0.01 - cls.kd * 0.1
    diff = cls.kp_pitch * math.radians(-1.0) + cls.ki_pitch * math.radians(-1.0) * 0.01 + cls.kd_pitch * 0.2
    assert (Ff, Fb) == pytest.approx((coll - diff, coll + diff), rel=1e-12)


def test_a_class_and_its_file_fly_the_same():
    spec = load_user_spec(f"{EXAMPLE}:MyController")
    by_file = run_test("step_m30_0", f"{EXAMPLE}:MyController")
    by_class = run_test("step_m30_0", spec.cls)
    assert np.array_equal(by_file.trajectory.x, by_class.trajectory.x)
    assert isinstance(controller_of(spec.cls), UserSpec)


def test_the_constructor_gets_the_arguments_it_names(tmp_path):
    f = tmp_path / "c.py"
    f.write_text(
        textwrap.dedent("""
        SEEN = []
        class NoArgs:
            period = 0.02
            def reset(self): pass
            def update(self, t, x, ref): return (0.1, 0.1)
        class Held(NoArgs):
            def __init__(self, initial_thrust, **rest):
                SEEN.append((initial_thrust, sorted(rest)))
    """)
    )
    run = run_test("disturbance", f"{f}:NoArgs", duration=1.0)
    assert run.trajectory.meta["period"] == 0.02
    spec = load_user_spec(f"{f}:Held")
    run_test("disturbance", spec, duration=1.0)
    import sys

    seen = sys.modules[spec.cls.__module__].SEEN
    assert seen[0][0] > 0 and seen[0][1] == ["params", "saturation"]


BROKEN = [
    ("", "{f}:Missing", ["c.py", "no class 'Missing' in the file", "classes there: Good"]),
    ("", "{d}/none.py:C", ["none.py: no such file"]),
    ("", "{f}", ["give FILE.py:ClassName"]),
    ("def oops(:\n", "{f}:Good", ["c.py: the file does not load: SyntaxError", "(line 1"]),
    (
        "import not_a_module_xyz\n",
        "{f}:Good",
        ["the file does not load: ModuleNotFoundError", "not_a_module_xyz", "(line 1)"],
    ),
    ("raise RuntimeError('at import')\n", "{f}:Good", ["RuntimeError: at import (line 1)"]),
    ("Good = 3\n", "{f}:Good", ["Good is a int, not a class"]),
    ("class Bad:\n    period = 0.01\n    def reset(self): pass\n", "{f}:Bad", ["Bad has no method update()"]),
    ("class Bad(Good):\n    period = 0.003\n", "{f}:Bad", ["Bad.period = 0.003", "multiple of 2 ms"]),
    ("class Bad(Good):\n    period = 0.5\n", "{f}:Bad", ["Bad.period = 0.5"]),
    ("class Bad(Good):\n    period = None\n", "{f}:Bad", ["Bad.period = None"]),
    (
        "class Bad(Good):\n    def __init__(self, gains): pass\n",
        "{f}:Bad",
        ["Bad() needs an argument 'gains'", "params=…, saturation=…, initial_thrust=…"],
    ),
    (
        "class Bad(Good):\n    def __init__(self, params):\n        1 / 0\n",
        "{f}:Bad",
        ["Bad() raised ZeroDivisionError: division by zero (line 7)"],
    ),
    (
        "class Bad(Good):\n    def update(self, t, x, ref):\n        return x[7]\n",
        "{f}:Bad",
        ["Bad.update() raised IndexError", "(line 7)"],
    ),
    (
        "class Bad(Good):\n    def update(self, t, x, ref):\n        return (1, 2, 3)\n",
        "{f}:Bad",
        ["Bad.update() returned (1, 2, 3) at t = 0.000 s", "two finite thrusts"],
    ),
    (
        "class Bad(Good):\n    def update(self, t, x, ref):\n        return (float('nan'), 0)\n",
        "{f}:Bad",
        ["returned (nan, 0)"],
    ),
    (
        "class Bad(Good):\n    def reset(self):\n        raise KeyError('k')\n",
        "{f}:Bad",
        ["Bad.reset() raised KeyError"],
    ),
]

GOOD = "class Good:\n    period = 0.01\n    def reset(self): pass\n    def update(self, t, x, ref): return (0.1, 0.1)\n"


@pytest.mark.parametrize("body, target, words", BROKEN, ids=[b[1] + ":" + b[0][:20] for b in BROKEN])
def test_a_broken_controller_file_is_one_message_naming_it(tmp_path, body, target, words):
    f = tmp_path / "c.py"
    f.write_text(body if body.startswith(("def oops", "import", "raise")) else GOOD + body)
    with pytest.raises(ControllerFileError) as info:
        run_test("step_m30_0", target.format(f=f, d=tmp_path), duration=0.5)
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message, (w, message)


def test_the_builtin_controllers_have_the_interface_documented():
    c = build_controller(Params())
    assert isinstance(c.period, float) and callable(c.reset) and callable(c.update)
    c.reset()
    assert np.shape(c.update(0.0, np.zeros(6), np.array([math.nan, 0.0, 0.0]))) == (2,)
