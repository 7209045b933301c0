"""The rig a run was flown on, in the run's CSV, and the whole identified rig, in its TOML.

A run's CSV may start with comment lines (``#``). The lab's download and ``uotcs test
--out``'s ``trajectory.csv`` carry one that records the rig the run was flown on, as JSON
after ``RIG_PREFIX``::

    # uotcs rig: {"source": "uotcs-lab", "params": {...}, "bench": {...}, "f_max_N": 0.5, ...}
    t_s,travel_deg,elevation_deg,...

``params`` are the ``Params`` fields (SI), ``bench`` the ``[bench]`` table of a parameter
file (``model.bench.Plant.as_table``: rotor lag, dead zone, encoder counts, rate filter,
friction, thrust curve, full scale), ``f_max_N`` the thrust limit (null: no saturation),
``noise_deg`` the sensor noise the controller saw. ``uotcs identify`` takes the bench fields
it does not fit (dead zone, encoders, rate filter, thrust curve, full scale) and the thrust
limit from it, and the parameters it does not fit (masses, lengths) when no ``--params`` is
given; a bench's own logger need not write it (then they come from ``--params``, or the ideal
rig is assumed, and the output says so).

``write_identified`` writes the whole rig: every ``[params]`` field and every ``[bench]``
field, each marked in a comment as fitted (with its 95 % interval) or assumed (and from where).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..model.bench import BENCH_KEYS, Plant, bench_of
from ..model.params import PARAM_NAMES, PARAM_UNITS, Params

__all__ = ["RIG_PREFIX", "RunRig", "rig_header", "rig_header_of_test", "parse_rig", "write_identified"]

RIG_PREFIX = "# uotcs rig: "


@dataclass(frozen=True)
class RunRig:
    """The rig of a run's header: its parameters, bench (a Plant), thrust limit [N] (None:
    no saturation), the controller's sensor noise [deg] and who wrote it."""

    params: Params
    plant: Plant
    f_max: float | None
    noise_deg: float
    source: str


def _num(v: float) -> float:
    return float(f"{float(v):.12g}")


def rig_header(
    params: Params, plant: Plant, *, friction=None, f_max: float | None = 0.5, noise_deg: float = 0.0, source: str = ""
) -> str:
    """The header line (with its newline) recording that a run was flown on ``params`` and
    ``plant``; ``friction`` (3,) [N m s/rad], when given, replaces the plant's (the rig's
    total: a test's own plus its plant's, or the lab's friction sliders)."""
    table = plant.as_table()
    if friction is not None:
        table["friction"] = [_num(v) for v in friction]
    table = {
        k: ([_num(x) if not isinstance(x, int) else x for x in v] if isinstance(v, list) else _num(v))
        for k, v in table.items()
    }
    data = {
        "source": source,
        "params": {n: _num(getattr(params, n)) for n in PARAM_NAMES},
        "bench": table,
        "f_max_N": None if f_max is None else _num(f_max),
        "noise_deg": _num(noise_deg),
    }
    return RIG_PREFIX + json.dumps(data, separators=(", ", ": "), allow_nan=False) + "\n"


def rig_header_of_test(test) -> str:
    """The header line of a run of a studio test (``studio_tests.StudioTest``): its rig (the
    model and eq. (8) balance applied), plant, total friction and thrust limit."""
    sat = test.saturation
    return rig_header(
        test.rig(),
        test.plant,
        friction=test.total_friction(),
        f_max=sat.f_max if sat.enabled else None,
        source=f"uotcs test {test.name}",
    )


def parse_rig(line: str, where: str = "the run's header") -> RunRig:
    """A ``rig_header`` line read back; ValueError naming what is wrong."""
    if not line.startswith(RIG_PREFIX):
        raise ValueError(f"{where}: not a rig line (it starts {line[:20]!r}, not {RIG_PREFIX!r})")
    try:
        data = json.loads(line[len(RIG_PREFIX) :])
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: the rig line is not JSON ({exc.msg} at character {exc.pos})") from None
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("params"), dict)
        or not isinstance(data.get("bench"), dict)
    ):
        raise ValueError(f"{where}: the rig line needs 'params' and 'bench' tables")
    unknown = sorted(set(data) - {"source", "params", "bench", "f_max_N", "noise_deg"})
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown} in the rig line")
    try:
        params = Params.from_dict(data["params"], source=where)
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    plant = bench_of(data["bench"], f"{where} (bench)")
    f_max = data.get("f_max_N", 0.5)
    if f_max is not None and (
        isinstance(f_max, bool)
        or not isinstance(f_max, (int, float))
        or not math.isfinite(f_max)
        or not 0.0 < f_max <= 5.0
    ):
        raise ValueError(f"{where}: f_max_N must be a number from 0 to 5 N or null, got {f_max!r}")
    noise = data.get("noise_deg", 0.0)
    if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not math.isfinite(noise) or noise < 0:
        raise ValueError(f"{where}: noise_deg must be a number >= 0, got {noise!r}")
    return RunRig(
        params,
        Plant("header", f"the rig of {where}", plant.actuators, plant.sensors, plant.friction),
        None if f_max is None else float(f_max),
        float(noise),
        str(data.get("source", "")),
    )


def _toml_value(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(int(v)) if isinstance(v, int) and not isinstance(v, bool) else repr(float(v))


def _bench_note(result, key: str, fitted: dict) -> str:
    """The comment of a ``[bench]`` field: its unit, and fitted (± 95 %) or assumed (from where)."""
    assumed = f"assumed: {result.bench_source}"

    def note(name):
        e = fitted[name]
        return f"fitted: {e.interval_text()}" if e.determined else f"{assumed}; {e.status_text()}"

    if key == "rotor_tau_s":
        return f"s; {note('rotor_tau_s')}"
    if key == "friction":
        return f"N m s/rad; travel {assumed}; elevation {note('friction_elevation')}; pitch {note('friction_pitch')}"
    unit = {"dead_zone_N": "N; ", "counts_per_rev": "counts; ", "rate_filter_s": "s; ", "full_scale_N": "N; "}
    return unit.get(key, "") + assumed


def write_identified(path, result, command: str = "uotcs identify") -> Path:
    """The identified rig as a parameter file (``load_params`` and ``load_bench`` read it):
    every parameter and bench field, each with a comment saying fitted (value ± 95 %
    interval) or assumed (and where it comes from)."""
    path = Path(path)
    fitted = {e.name: e for e in result.estimates}
    lines = [
        f"# UOTCS helicopter parameters identified by `{command}` (SI units; uotcs_core/model/params.py).",
        "# Each value says where it comes from: 'fitted' (this run determined it; 95 % interval from the fit)",
        "# or 'assumed' (this run did not fit it, or could not determine it: the value of the source named).",
    ]
    lines += [f"# {line}" for line in result.verdict]
    lines.append("[params]")
    twins = {"Iya": "Ixa", "Ixh": "Izh"}
    for name in PARAM_NAMES:
        value = getattr(result.params, name)
        est = fitted.get(twins.get(name, name))
        if est is not None and est.determined:
            note = f"fitted: {est.interval_text()}" + (f" (= {twins[name]})" if name in twins else "")
        elif est is not None:
            note = f"assumed: {result.base_source}'s value; {est.status_text()}"
        else:
            note = f"assumed: {result.base_source}"
        lines.append(f"{name} = {value!r}  # {PARAM_UNITS[name]}; {note}")
    lines += [
        "",
        "# the bench: rotor lag [s], dead zone [N], encoder counts per rev (travel, elevation, pitch), rate",
        "# filter [s], viscous friction [N m s/rad] (travel, elevation, pitch), thrust curve, full scale [N]",
        "[bench]",
    ]
    table = result.bench.as_table()
    for key in BENCH_KEYS:
        lines.append(f"{key} = {_toml_value(table[key])}  # {_bench_note(result, key, fitted)}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
