"""Reproducible on another machine (issue 23): the fast-math canary and the provenance key.

Without fast-math every +, −, ×, ÷ of a kernel is one IEEE operation in source order, so
numba's machine code and the interpreter round alike: the compiled kernels must give the
bits of their own Python run by CPython. Fast-math lets LLVM fuse multiply-adds and
reassociate, and the bits move — yet the reduced study's numbers outside the LQR by at
most 4.6e-13 relative, under the 1e-12 it is held to on another machine
(``python benchmarks/reproducibility.py study --fastmath``): hence this test.

The reference is each kernel's own source (``py_func``), its compiled callees replaced by
their Python, run by CPython on doubles (Python floats and numpy float64 scalars, both one
IEEE operation each), with two substitutions that keep it the same arithmetic:

* ``x**2`` (the generated terms) is run as ``x*x``: numba compiles a constant integer power
  into multiplications, CPython calls libm's pow, which is not x*x in the last bit for
  about 1 argument in 1000 (measured: 344 of 400 000);
* ``np.sin``/``np.cos``/``np.isfinite`` are ``math``'s: the same libm functions the compiled
  code calls (measured equal bit for bit over 400 000 arguments on the development box).

The positive control compiles the project's own ``_kernels.py`` with ``_FASTMATH = True``
in a subprocess (numba cache in a temporary folder) and checks that the same comparison
fails there, so the canary cannot pass vacuously.
"""

from __future__ import annotations

import ast
import inspect
import json
import math
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import numba
import numpy as np

from uotcs_core.model import _generated_dynamics as gen
from uotcs_core.model import _kernels
from uotcs_core.model.params import Params

ROWS = 67  # one block of 64 lanes, and 3 rows left over that the batch steps one by one
STEPS = 25
DT = 0.002


class _IntegerSquare(ast.NodeTransformer):
    """``x**2`` -> ``x*x``, as numba compiles it."""

    def visit_BinOp(self, node):
        self.generic_visit(node)
        if isinstance(node.op, ast.Pow) and isinstance(node.right, ast.Constant) and node.right.value == 2:
            return ast.BinOp(node.left, ast.Mult(), node.left)
        return node


def _all_terms_python():
    tree = ast.parse(textwrap.dedent(inspect.getsource(gen.all_terms)))
    namespace = {"cos": math.cos, "sin": math.sin}
    exec(compile(ast.fix_missing_locations(_IntegerSquare().visit(tree)), gen.__file__, "exec"), namespace)
    return namespace["all_terms"]


_MATH = types.SimpleNamespace(sin=math.sin, cos=math.cos, isfinite=math.isfinite)


def plain_python(kernels, name: str):
    """The kernel ``kernels.<name>`` as plain Python: its source, every compiled callee
    replaced by its own plain Python (``all_terms`` by ``_all_terms_python``)."""
    done = {}

    def plain(dispatcher):
        if dispatcher is kernels._all_terms:
            return _all_terms_python()
        f = dispatcher.py_func
        if f not in done:
            g = dict(f.__globals__, np=_MATH)
            done[f] = types.FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__)
            for callee in f.__code__.co_names:
                if isinstance(f.__globals__.get(callee), numba.core.registry.CPUDispatcher):
                    g[callee] = plain(f.__globals__[callee])
        return done[f]

    return plain(getattr(kernels, name))


def _inputs(seed: int = 0):
    """Random rigs (every parameter × U(0.7, 1.3)), states, thrusts, friction and torques;
    the odd rows with stops close enough to be hit."""
    rng = np.random.default_rng(seed)
    base = Params().as_array()
    P = base * rng.uniform(0.7, 1.3, (ROWS, base.size))
    P[:, -1] = base[-1]  # g
    X = np.column_stack([rng.uniform(-3, 3, ROWS), rng.uniform(-0.9, 0.9, (ROWS, 2)), rng.uniform(-2, 2, (ROWS, 3))])
    U = rng.uniform(0.0, 0.5, (ROWS, 2))
    FR = rng.uniform(0.0, 0.01, (ROWS, 3))
    LO, HI = np.full((ROWS, 3), -np.inf), np.full((ROWS, 3), np.inf)
    LO[1::2, 1:], HI[1::2, 1:] = -0.8, 0.8  # elevation and pitch start in ±0.9
    TAU = rng.uniform(-0.01, 0.01, (ROWS, STEPS, 3))
    return P, X, U, FR, LO, HI, TAU


def kernel_mismatches(
    kernels=_kernels, names=("rk4_record", "rk4_record_tau", "rk4_record_lag", "rk4_batch_serial", "rk4_batch")
) -> dict[str, int]:
    """For each kernel of the module ``kernels``: how many of its state values (ROWS rigs
    × STEPS steps × 6) differ in their bits from the plain Python run of the same code.
    The batch kernels (64 lanes side by side, serial and parallel) must give the scalar
    kernel's bits, so they are held to its Python."""
    P, X, U, FR, LO, HI, TAU = _inputs()
    decay, ratio = math.exp(-DT / 0.05), 0.05 / DT  # a rotor lag of 50 ms

    def record(f, kind):  # every rig's STEPS steps through the record kernel f
        out = np.full((ROWS, STEPS, 6), np.nan)
        for r in range(ROWS):
            if kind == "rk4_record":
                f(P[r], X[r].copy(), U[r], FR[r], DT, LO[r], HI[r], out[r])
            elif kind == "rk4_record_tau":
                f(P[r], X[r].copy(), U[r], FR[r], DT, LO[r], HI[r], out[r], TAU[r])
            else:
                f(
                    P[r],
                    X[r].copy(),
                    U[r].copy(),
                    np.zeros(2),
                    decay,
                    ratio,
                    1.0 - decay,
                    FR[r],
                    DT,
                    LO[r],
                    HI[r],
                    out[r],
                    TAU[r],
                    np.empty((STEPS, 2)),
                )
        return out

    refs = {}
    out = {}
    for name in names:
        kind = "rk4_record" if name.startswith("rk4_batch") else name
        if kind not in refs:
            refs[kind] = record(plain_python(kernels, kind), kind)
        if name.startswith("rk4_batch"):
            got, x = np.full((ROWS, STEPS, 6), np.nan), X.copy()
            for s in range(STEPS):
                getattr(kernels, name)(P, x, U, FR, DT, 1, LO, HI)
                got[:, s] = x
        else:
            got = record(getattr(kernels, name), kind)
        if not np.isfinite(refs[kind]).all():
            raise AssertionError(f"{kind}: a rig diverged; the comparison needs every step")
        out[name] = int(np.sum(got.view(np.int64) != refs[kind].view(np.int64)))
    return out


def test_the_compiled_kernels_give_the_bits_of_plain_python():
    """The kernels as the project compiles (or loads from numba's cache) them: a fast-math
    build, or a stale fast-math cache (issue 8), fails here."""
    assert not _kernels._FASTMATH
    assert kernel_mismatches() == {
        "rk4_record": 0,
        "rk4_record_tau": 0,
        "rk4_record_lag": 0,
        "rk4_batch_serial": 0,
        "rk4_batch": 0,
    }


def fast_math_mismatches(folder: Path, names=("rk4_record",)) -> dict[str, int]:
    """``kernel_mismatches`` of the project's _kernels.py with ``_FASTMATH = True``,
    compiled in a subprocess into a numba cache in ``folder``."""
    source = Path(_kernels.__file__).read_text(encoding="utf-8")
    assert source.count("\n_FASTMATH = False\n") == 1
    (folder / "_kernels.py").write_text(
        source.replace("\n_FASTMATH = False\n", "\n_FASTMATH = True\n"), encoding="utf-8"
    )
    code = textwrap.dedent(f"""
        import importlib.util, json, sys
        import uotcs_core.model
        spec = importlib.util.spec_from_file_location("uotcs_core.model._kernels", {str(folder / "_kernels.py")!r})
        kernels = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = kernels
        spec.loader.exec_module(kernels)
        assert kernels._FASTMATH and kernels.rk4_record.targetoptions["fastmath"]
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_reproducible import kernel_mismatches
        print(json.dumps(kernel_mismatches(kernels, names={tuple(names)!r})))
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "numba_cache")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_the_canary_sees_fast_math(tmp_path):
    """Positive control: the project's _kernels.py with ``_FASTMATH = True``, compiled in a
    subprocess into a temporary numba cache, fails the same comparison."""
    seen = fast_math_mismatches(tmp_path)
    # ``python tests/test_reproducible.py`` on the development box (AMD EPYC, znver3): 927
    # of the 10 050 values differ for this kernel (5 of 402 after the first step), by up
    # to 1.0e-13 relative. The scalar kernel only, to keep the compile short (~3 s); with
    # all five compiled so (~18 s): tau 852, lag 883, batch serial and parallel 984 each.
    assert seen["rk4_record"] > 0, seen


def test_published_json_records_its_environment():
    from uotcs_core.experiments.provenance import environment
    from uotcs_core.experiments.studio import RunList

    env = environment()
    assert {
        "python",
        "numpy",
        "scipy",
        "numba",
        "llvmlite",
        "platform",
        "libc",
        "cpu",
        "numba_target",
        "cpu_flags",
        "openblas",
        "settings",
    } <= set(env)
    assert env["numpy"] == np.__version__ and env["numba"] == numba.__version__ and env["cpu"]
    assert env == json.loads(json.dumps(env)) and environment() is not environment()
    assert json.loads(RunList().to_json())["environment"] == env
    checked_in = json.loads((Path(__file__).parent / "data" / "fairfight_smoke" / "fairfight.json").read_text())
    assert set(checked_in["environment"]) == set(env)


if __name__ == "__main__":  # the counts the comments quote
    import tempfile

    print("as the project builds them:", kernel_mismatches())
    with tempfile.TemporaryDirectory() as folder:
        print(
            "with _FASTMATH = True:    ",
            fast_math_mismatches(
                Path(folder), names=("rk4_record", "rk4_record_tau", "rk4_record_lag", "rk4_batch_serial", "rk4_batch")
            ),
        )
