"""The design studio (issue 15; docs/studio.md): tests as data and TOML (``tests``, ``files``,
``faults``), specifications (``specs``), instant runs and the run list (``run``), the linear
analysis of the loop (``analysis``), flights as lessons (``flights``), your own controller
(``user``). Its API, ``from uotcs_core.experiments import studio`` then ``studio.run_test`` …,
is ``api``'s names, loaded at first use: importing one of the studio's modules (e.g. the
faults, which the mystery rounds and the lesson format need) does not load them all, which
would import the lesson format back while it is being imported.
"""

from __future__ import annotations

__all__ = [
    "LoopAnalysis",
    "Margins",
    "analyze",
    "operating_point",
    "EncoderBias",
    "EncoderStuck",
    "ExtraFriction",
    "ThrustLoss",
    "TorquePulse",
    "load_test",
    "parse_test",
    "RunList",
    "TestRun",
    "config_from_dict",
    "config_to_dict",
    "run_test",
    "SPEC_METRICS",
    "Spec",
    "SpecResult",
    "evaluate_specs",
    "load_specs",
    "spec_sheet_csv",
    "spec_sheet_markdown",
    "STANDARD_TESTS",
    "Event",
    "SetpointChange",
    "StudioTest",
    "get_test",
    "ControllerFileError",
    "UserSpec",
    "load_user_spec",
]


def __getattr__(name: str):
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
