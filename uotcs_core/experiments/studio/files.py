"""Custom studio tests in TOML, in the lesson format's style (docs/studio.md has the keys).

Degrees, seconds, newtons and SI parameters, key names with their unit; every key is
checked when the file is loaded, and a mistake is one :class:`LessonError` naming the
file, the dotted key, the value and what is allowed — the same checks and messages as
lessons (``lesson_schema``), whose ``[params]``, ``[initial]``, ``[saturation]`` and
``[friction]`` tables a test file shares.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import replace
from pathlib import Path

from ...model.bench import BENCH_KEYS, bench_of, plant as bench_plant
from ...model.limits import LAB_STOPS, Saturation
from ...model.params import Params
from ...signals import AXES, LIMITS
from ..lessons.schema import MAX_DURATION, TOP_KEYS as LESSON_KEYS, Key, LessonError, check_table, rig_params
from .faults import FAULT_KINDS, ROTORS, ExtraFriction, ThrustLoss, TorquePulse
from .specs import SPEC_KEYS, check_specs, parse_specs
from .tests import STANDARD_TESTS, SetpointChange, StudioTest

__all__ = ["TEST_KEYS", "FAULT_KEYS", "parse_test", "load_test"]

_T = Key("float", "time from the start of the run", None, "s", 0.0, MAX_DURATION, required=True)

#: Which optional fault keys each kind takes (besides kind and t_s).
FAULT_KEYS: dict[str, tuple[str, ...]] = {
    "thrust_loss": ("rotor", "loss", "ramp_s"),
    "travel_friction": ("friction", "axis"),
    "encoder_bias": ("axis", "bias_deg"),
    "encoder_stuck": ("axis",),
}
_FAULT_REQUIRED = {
    "thrust_loss": ("rotor", "loss"),
    "travel_friction": ("friction",),
    "encoder_bias": ("axis", "bias_deg"),
    "encoder_stuck": ("axis",),
}

TEST_KEYS: dict[str, Key] = {
    "title": Key("str", "the test's title", required=True),
    "summary": Key("str", "one line saying what the test does", ""),
    "duration_s": Key("float", "length of the run", 25.0, "s", 0.0, MAX_DURATION, open_lo=True),
    "model": LESSON_KEYS["model"],
    "balance_at_deg": LESSON_KEYS["balance_at_deg"],
    "params": LESSON_KEYS["params"],
    "initial": LESSON_KEYS["initial"],
    "saturation": LESSON_KEYS["saturation"],
    "friction": LESSON_KEYS["friction"],
    "stops": Key("bool", "the rig's mechanical stops (elevation ±45°, pitch ±60°)", True),
    "plant": LESSON_KEYS["plant"],
    "rig": Key(
        "table",
        "the actuators and sensors, changing the plant's (model.bench)",
        {},
        sub={
            "rotor_tau_s": Key("float", "rotor thrust lag time constant", None, "s", 0.0, 1.0),
            "dead_zone_N": Key("float", "commands below this give no thrust", None, "N", 0.0, 0.5),
            "counts_per_rev": Key(
                "table",
                "encoder counts per turn: travel, elevation, pitch",
                None,
                sub={a: Key("int", f"{a} encoder (0 = exact)", 0, "counts", 0, 1 << 24) for a in AXES},
            ),
            "rate_filter_s": Key("float", "low-pass of the rate estimate", None, "s", 0.0, 1.0),
            "thrust_curve": Key("float", "shape of the voltage→thrust map (0 linear, 1 quadratic)", None, "", 0.0, 1.0),
            "full_scale_N": Key("float", "thrust at full voltage", None, "N", 0.01, 5.0),
            "thrust_asymmetry": Key(
                "float", "the front rotor gives 1 + a, the back 1 − a times the thrust", None, "", -0.5, 0.5
            ),
        },
    ),
    "reference": Key(
        "table_list",
        "setpoint changes: a step, or a ramp over ramp_s",
        (),
        sub={
            "axis": Key("str", "the axis whose setpoint changes", None, choices=AXES, required=True),
            "t_s": _T,
            "to_deg": Key(
                "float",
                "the new setpoint (±180 travel, ±45 elevation and pitch)",
                None,
                "deg",
                -180.0,
                180.0,
                required=True,
            ),
            "ramp_s": Key(
                "float", "0 = a step; > 0: a ramp of this length from the setpoint before", 0.0, "s", 0.0, MAX_DURATION
            ),
        },
    ),
    "disturbance": Key(
        "table_list",
        "torque pulses on a joint",
        (),
        sub={
            "axis": Key("str", "the joint pushed", None, choices=AXES, required=True),
            "t_s": _T,
            "duration_s": Key("float", "how long the push lasts", None, "s", 0.0, 60.0, open_lo=True, required=True),
            "torque_Nm": Key(
                "float", "the torque (> 0 turns the joint's angle up)", None, "N m", -2.0, 2.0, required=True
            ),
        },
    ),
    "faults": Key(
        "table_list",
        "faults of the rig",
        (),
        sub={
            "kind": Key("str", "what fails", None, choices=tuple(FAULT_KINDS), required=True),
            "t_s": Key("float", "when it starts", 0.0, "s", 0.0, MAX_DURATION),
            "rotor": Key("str", "thrust_loss: which rotor", None, choices=ROTORS),
            "loss": Key("float", "thrust_loss: the fraction of thrust lost", None, "", 0.0, 1.0),
            "ramp_s": Key(
                "float", "thrust_loss: 0 = at once, > 0 = fading over this time", 0.0, "s", 0.0, MAX_DURATION
            ),
            "friction": Key("float", "travel_friction: viscous friction added", None, "N m s/rad", 0.0, 0.5),
            "axis": Key(
                "str", "encoder_*: the encoder (travel_friction: the joint, default travel)", None, choices=AXES
            ),
            "bias_deg": Key("float", "encoder_bias: what the encoder adds to the angle", None, "deg", -30.0, 30.0),
        },
    ),
    "specs": Key("table_list", "pass/fail limits (docs/studio.md)", (), sub=SPEC_KEYS),
}


def _reference(file, i, r) -> SetpointChange:
    rng = LIMITS[r["axis"]]
    if not rng.lo <= r["to_deg"] <= rng.hi:
        raise LessonError(
            file,
            f"reference[{i}].to_deg",
            r["to_deg"],
            f"out of range for {r['axis']}",
            f"a number, {rng.lo:g} <= x <= {rng.hi:g} deg",
        )
    return SetpointChange(r["axis"], r["t_s"], r["to_deg"], r.get("ramp_s", 0.0))


def _fault(file, i, f):
    kind, p = f["kind"], f"faults[{i}]"
    allowed = set(FAULT_KEYS[kind]) | {"kind", "t_s"}
    for key in f:
        if key not in allowed:
            raise LessonError(
                file, f"{p}.{key}", f[key], f"not a key of a {kind} fault", "keys " + ", ".join(sorted(allowed))
            )
    for key in _FAULT_REQUIRED[kind]:
        if key not in f:
            raise LessonError(file, f"{p}.{key}", None, f"a {kind} fault needs it", describe_key(key))
    args = {k: v for k, v in f.items() if k != "kind"}
    if kind == "travel_friction":
        return ExtraFriction(args["friction"], args.get("t_s", 0.0), args.get("axis", "travel"))
    if kind == "thrust_loss":
        return ThrustLoss(args["rotor"], args["loss"], args.get("t_s", 0.0), args.get("ramp_s", 0.0))
    return FAULT_KINDS[kind](**args)


def describe_key(key: str) -> str:
    from ..lessons.schema import describe_allowed

    return describe_allowed(TEST_KEYS["faults"].sub[key])


def _plant(file, name: str, given: dict):
    base = bench_plant(name)
    if not given:
        return base
    merged = {k: v for k, v in base.as_table().items() if k in BENCH_KEYS}
    merged.update(given)
    if "counts_per_rev" in given:
        merged["counts_per_rev"] = [given["counts_per_rev"].get(a, 0) for a in AXES]
    try:
        return replace(bench_of(merged, f"{file} [rig]"), name=f"{name} + [rig]")
    except ValueError as exc:
        raise LessonError(file, "rig", given, str(exc), "see docs/studio.md") from None


def parse_test(text: str, file="<test>", name: str = "test") -> StudioTest:
    """Validate test TOML ``text`` and build the test; LessonError naming file, key and value."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise LessonError(
            file,
            f"line {m.group(1) if m else 0}",
            "",
            f"not valid TOML ({exc})",
            "TOML syntax, e.g. duration_s = 20.0, [[reference]]",
        ) from None
    top = check_table(file, "", data, TEST_KEYS)
    if "Lw" in top.get("params", {}) and "balance_at_deg" in top:
        raise LessonError(
            file,
            "balance_at_deg",
            top["balance_at_deg"],
            "conflicts with params.Lw",
            "either params.Lw or balance_at_deg",
        )
    model = top.get("model", "first")
    rig_params(file, top, model, top.get("balance_at_deg"))  # the lessons' checks: values, the Lw range
    # the balance stays a property of the test, so that another rig (run_test(params=…)) keeps it
    base = Params().replace(**top.get("params", {}))
    initial = top.get("initial", {})
    sat = top.get("saturation", {})
    fr = top.get("friction", {})
    try:
        test = StudioTest(
            name=name,
            title=top["title"],
            summary=top.get("summary", ""),
            duration_s=top.get("duration_s", 25.0),
            params=base,
            model=model,
            balance_at_deg=top.get("balance_at_deg"),
            initial=(initial.get("travel_deg", 0.0), initial.get("elevation_deg"), initial.get("pitch_deg", 0.0)),
            held=initial.get("held", False),
            plant=_plant(file, top.get("plant", "paper"), top.get("rig", {})),
            saturation=Saturation(sat.get("enabled", True), sat.get("f_max_N", 0.5)),
            friction=tuple(fr.get(a, 0.0) for a in AXES),
            stops=LAB_STOPS if top.get("stops", True) else None,
            changes=tuple(_reference(file, i, r) for i, r in enumerate(top.get("reference", ()))),
            pulses=tuple(TorquePulse(**d) for d in top.get("disturbance", ())),
            faults=tuple(_fault(file, i, f) for i, f in enumerate(top.get("faults", ()))),
            specs=parse_specs(data.get("specs", ()), file),
        )
    except LessonError:
        raise
    except ValueError as exc:  # checks across keys: ramps that overlap, items after the end
        raise LessonError(file, "(test)", "", str(exc), "see docs/studio.md") from None
    try:
        check_specs(test.specs, test)
    except ValueError as exc:
        raise LessonError(file, "specs", "", str(exc), "a spec some event of the test measures") from None
    return test


def load_test(name_or_path) -> StudioTest:
    """A standard test by name, or a test file (``.toml``); ValueError/LessonError if neither."""
    text = str(name_or_path)
    if text in STANDARD_TESTS:
        return STANDARD_TESTS[text]
    path = Path(text).expanduser()
    if not text.endswith(".toml"):
        raise ValueError(f"unknown test {text!r}; standard tests: {', '.join(STANDARD_TESTS)} (or a .toml file)")
    if not path.is_file():
        raise ValueError(f"{text}: no such test file" if not path.exists() else f"{text}: not a file")
    try:
        content = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{text}: cannot be read ({exc})") from None
    return parse_test(content, path, path.stem)
