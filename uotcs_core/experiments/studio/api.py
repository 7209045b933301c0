"""The design studio's API in one place (issue 15; docs/studio.md). For the lab's UI:

    from uotcs_core.experiments import studio

    studio.STANDARD_TESTS, studio.load_test("step_m30_0" or "my_test.toml")     # tests
    run = studio.run_test(test, ControllerConfig(...) or "pid" or "file.py:Class", plant="bench")
    run.passed, run.lines(), run.results, run.event_metrics, run.trajectory
    runs = studio.RunList(); k = runs.add(run); runs.design(k); runs.to_csv(); runs.to_json()
    studio.spec_sheet_markdown(specs, run.results), studio.load_specs("specs.toml")
    a = studio.analyze(test, "flc"); a.lines(), a.to_dict(), a.bode_db("elevation")

Everything is headless and runs a built-in controller kind or a class the caller already
holds. A shared lab never loads a controller file sent from a browser (docs/studio.md).
"""

from .analysis import LoopAnalysis, Margins, analyze, operating_point
from .faults import EncoderBias, EncoderStuck, ExtraFriction, ThrustLoss, TorquePulse
from .files import load_test, parse_test
from .run import RunList, TestRun, config_from_dict, config_to_dict, run_test
from .specs import SPEC_METRICS, Spec, SpecResult, evaluate_specs, load_specs, spec_sheet_csv, spec_sheet_markdown
from .tests import STANDARD_TESTS, Event, SetpointChange, StudioTest, get_test
from .user import ControllerFileError, UserSpec, load_user_spec

# The names are the package's __all__ (uotcs_core/experiments/studio/__init__.py), which hands
# them out from here at first use; a test checks that every one of them is defined here.
