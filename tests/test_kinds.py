"""The registry of controller kinds (issue 25): adding a kind is one entry plus its own
code, and it shows everywhere kinds are listed, built or analysed — the CLI's choices, the
lab's dropdown, the lesson schema and the studio's linear analysis."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from uotcs_core.control import (
    AXIS_KINDS,
    KIND_TITLES,
    AxisKind,
    ControllerConfig,
    build_controller,
    gain_specs,
    register,
)
from uotcs_core.control.kinds import unregister
from uotcs_core.control.pid import PID, pid_linear_block, pid_specs

TITLE = "PD, stiff (a test's kind)"


@contextlib.contextmanager
def throwaway_kind():
    """A PD with its own default gains: one register() call, nothing else edited."""
    entry = AxisKind(
        "pdstiff",
        TITLE,
        lambda axis: pid_specs(3.0, 0.0, 2.5, with_integral=False),
        lambda g, anti, axis, rule_table, rows: PID(g["kp"], 0.0, g["kd"], g["tf"], name=f"{axis} pdstiff"),
        pid_linear_block,
    )
    register(entry)
    try:
        yield entry
    finally:
        unregister(entry.name)


def test_the_built_in_kinds_are_registered_once_with_titles():
    assert list(AXIS_KINDS) == ["flc", "flc-linear", "pid", "pd", "pid2dof", "lqr", "manual"]
    assert KIND_TITLES["pid2dof"] == "2-DOF PID" and KIND_TITLES["off"] == "off"
    with pytest.raises(ValueError, match="exists already"):
        register(AxisKind("pid", "again", lambda axis: {}))
    with pytest.raises(ValueError, match="one word"):
        AxisKind("p d", "bad", lambda axis: {})


def test_a_new_kind_is_built_configured_and_refused_when_gone():
    with throwaway_kind():
        assert "pdstiff" in AXIS_KINDS and KIND_TITLES["pdstiff"] == TITLE
        assert gain_specs("pdstiff", "elevation")["kp"].default == 3.0
        from uotcs_core.model.params import Params

        ctrl = build_controller(Params(), ControllerConfig("pdstiff", "pd"))
        assert isinstance(ctrl.elevation, PID) and ctrl.elevation.kp == 3.0 and ctrl.elevation.kind == "pdstiff"
    with pytest.raises(ValueError, match="unknown elevation controller 'pdstiff'"):
        ControllerConfig("pdstiff", "pd")


def test_a_new_kind_is_in_the_cli_choices_the_lesson_schema_and_the_analysis():
    from _cli import run_uotcs
    from uotcs_core.cli import build_parser
    from uotcs_core.experiments.lessons.schema import _CONTROLLER as CONTROLLER_KEYS
    from uotcs_core.experiments.studio.analysis import analyze

    with throwaway_kind():
        assert "pdstiff" in build_parser().parse_args(["lesson", "gains", "pdstiff", "elevation"]).kind
        res = run_uotcs("test", "step_m30_0", "--controller", "pdstiff,pd")
        assert res.returncode in (0, 1) and "pdstiff,pd (anti-windup on) on the paper rig" in res.stderr, res.stderr
        assert "pdstiff" in CONTROLLER_KEYS["elevation"].choices
        a = analyze("step_m30_0", "pdstiff,pd")
        assert len(a.poles) >= 4 and np.all(np.isfinite(a.poles))
        assert a.loops  # the loops' margins from the kind's own linear block
    res = run_uotcs("test", "step_m30_0", "--controller", "pdstiff,pd")
    assert res.returncode == 2 and "pdstiff" in res.stderr


def test_a_new_kind_is_in_the_labs_dropdown(lab, raw_tab, no_tabs_left):
    from _labtools import open_session

    with throwaway_kind():
        tab, s = open_session(lab, raw_tab)  # a tab opened after the kind was registered
        dropdown = s.view.handles["controller"].kinds["elevation"]
        assert TITLE in dropdown.options, dropdown.options
        tab.set_widget(tab.widget_uuid("elevation controller"), TITLE)
        from _labtools import wait_until

        assert wait_until(lambda: s.inputs.snapshot().config.elevation == "pdstiff", 5.0)
