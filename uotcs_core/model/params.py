"""Physical parameters of the UOTCS helicopter (the symbols of the paper's fig. 3a).

The paper prints no values. ``Params()`` is a physically plausible table-top rig fitted
to eq. (8) and Table 2 of the paper (SPEC section 3); ``uotcs calibrate``
reproduces the fit and ``docs/reproduction.md`` shows how close it is.

All values are SI. Lengths follow the DH table (Table 1, fig. 2):

=========  ======  ================================================================
field      unit    meaning
=========  ======  ================================================================
Laf        m       elevation pivot -> pitch bearing, along the main beam
Lc         m       elevation pivot -> main-beam centre of mass (toward the rotors)
Lw         m       elevation pivot -> counterweight, along the beam, far side
Lh         m       pitch axis -> each motor, along the rotor bar
h          m       main-beam axis -> rotor body (the body hangs h below the axis)
mp         kg      mass of one motor with its propeller (front = back)
mc         kg      counterweight mass
ma         kg      main-beam mass
mh         kg      helicopter body / pendulum-link mass (rotor bar and bearing)
Ixc        kg m^2  counterweight inertia about the beam axis (x7)
Izc        kg m^2  counterweight inertia about either transverse axis (y7, z7)
Ixp        kg m^2  motor inertia about both axes normal to the thrust (x5, y5)
Izp        kg m^2  motor inertia about the thrust axis (z5)
Ixa        kg m^2  main-beam inertia about x2 (the "up" axis at rest)
Iya        kg m^2  main-beam inertia about y2 (the elevation axis direction)
Iza        kg m^2  main-beam inertia about z2 (the beam's own axis)
Ixh        kg m^2  body inertia about x4 (thrust direction at zero pitch)
Iyh        kg m^2  body inertia about y4 (along the rotor bar)
Izh        kg m^2  body inertia about z4 (the pitch axis)
g          m/s^2   gravitational acceleration
=========  ======  ================================================================

``Params().second_model()`` is the paper's reference [1] model: the main beam and the
pendulum link have neither mass nor inertia, everything else is unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Params", "PARAM_NAMES", "PARAM_UNITS", "load_params", "save_params"]

PARAM_UNITS: dict[str, str] = {
    "Laf": "m",
    "Lc": "m",
    "Lw": "m",
    "Lh": "m",
    "h": "m",
    "mp": "kg",
    "mc": "kg",
    "ma": "kg",
    "mh": "kg",
    "Ixc": "kg m^2",
    "Izc": "kg m^2",
    "Ixp": "kg m^2",
    "Izp": "kg m^2",
    "Ixa": "kg m^2",
    "Iya": "kg m^2",
    "Iza": "kg m^2",
    "Ixh": "kg m^2",
    "Iyh": "kg m^2",
    "Izh": "kg m^2",
    "g": "m/s^2",
}

# Physics needs these strictly positive: without them there is no lever arm, no
# counterweight, no motor mass or no gravity, and the model degenerates.
_POSITIVE = ("Laf", "Lw", "Lh", "h", "mp", "mc", "g")
# These may be zero (the second model zeroes the beam and the pendulum link).
_NON_NEGATIVE = ("ma", "mh", "Ixc", "Izc", "Ixp", "Izp", "Ixa", "Iya", "Iza", "Ixh", "Iyh", "Izh")
# Lc may lie on either side of the pivot.


@dataclass(frozen=True)
class Params:
    """Parameters of the first (full) model; see the module docstring for the table.

    The defaults are ``uotcs calibrate``'s fit rounded to three significant figures, with
    the paper's Lw = 0.2235 m (the rig rests at −15° with the motors off).
    """

    Laf: float = 0.441
    Lc: float = 0.0778
    Lw: float = 0.2235
    Lh: float = 0.13
    h: float = 0.0113
    mp: float = 0.522
    mc: float = 2.79
    ma: float = 0.449
    mh: float = 0.3
    Ixc: float = 0.001
    Izc: float = 0.003
    Ixp: float = 0.000205
    Izp: float = 0.0003
    Ixa: float = 0.0346
    Iya: float = 0.0346
    Iza: float = 0.0002
    Ixh: float = 0.0057
    Iyh: float = 0.0002
    Izh: float = 0.0057
    g: float = 9.81

    def __post_init__(self) -> None:
        for name in PARAM_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"Params.{name} must be a number in {PARAM_UNITS[name]}, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"Params.{name} must be finite, got {value!r}")
            if name in _POSITIVE and value <= 0.0:
                raise ValueError(f"Params.{name} must be > 0 {PARAM_UNITS[name]}, got {value!r}")
            if name in _NON_NEGATIVE and value < 0.0:
                raise ValueError(f"Params.{name} must be >= 0 {PARAM_UNITS[name]}, got {value!r}")
            # Store plain floats so that equality, hashing and TOML output are uniform.
            object.__setattr__(self, name, float(value))
        import numpy as np

        # Cached read-only row for the compiled kernels (not a dataclass field).
        row = np.array([getattr(self, name) for name in PARAM_NAMES], dtype=float)
        row.setflags(write=False)
        object.__setattr__(self, "_row", row)

    # -- variants -----------------------------------------------------------------------
    def replace(self, **changes: float) -> "Params":
        """A copy with some fields changed (validated like the constructor)."""
        unknown = sorted(set(changes) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; valid names are {list(PARAM_NAMES)}")
        return dataclasses.replace(self, **changes)

    def second_model(self) -> "Params":
        """The paper's reference [1] model: main beam and pendulum link massless."""
        return self.replace(ma=0.0, mh=0.0, Ixa=0.0, Iya=0.0, Iza=0.0, Ixh=0.0, Iyh=0.0, Izh=0.0)

    @property
    def is_second_model(self) -> bool:
        return all(getattr(self, n) == 0.0 for n in ("ma", "mh", "Ixa", "Iya", "Iza", "Ixh", "Iyh", "Izh"))

    # -- conversions ---------------------------------------------------------------------
    def as_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in PARAM_NAMES}

    def as_array(self):
        """The fields as a read-only float array in ``PARAM_NAMES`` order (the kernels' layout)."""
        return self._row

    @classmethod
    def from_dict(cls, values: dict, *, source: str = "parameters") -> "Params":
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"{source}: unknown key(s) {unknown}; valid keys are {list(PARAM_NAMES)}")
        return cls(**values)


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Params))


def load_params(path: str | Path) -> Params:
    """Read a parameter set from TOML; keys left out keep the default value.

    The file holds flat ``name = value`` lines in SI units, optionally under a
    ``[params]`` table, plus an optional ``model = "first" | "second"``.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from exc
    data.pop("bench", None)  # the rig's actuators and sensors: model.bench.load_bench reads them
    if "params" in data:
        extra = sorted(set(data) - {"params", "model"})
        if extra:
            raise ValueError(f"{path}: unknown top-level key(s) {extra}; put parameters under [params]")
        values = dict(data["params"])
        model = data.get("model", "first")
    else:
        values = dict(data)
        model = values.pop("model", "first")
    if model not in ("first", "second"):
        raise ValueError(f"{path}: model = {model!r} is not allowed; use 'first' or 'second'")
    try:
        params = Params.from_dict(values, source=str(path))
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{path}: {exc}") from exc
    return params.second_model() if model == "second" else params


def save_params(params: Params, path: str | Path, bench: dict | None = None) -> None:
    """Write ``params`` as TOML that ``load_params`` reads back exactly; ``bench`` (a
    ``Plant.as_table()``) adds the rig's actuators, sensors and friction as ``[bench]``."""
    lines = ["# UOTCS helicopter parameters, SI units (see uotcs_core/model/params.py)", "[params]"]
    for name in PARAM_NAMES:
        lines.append(f"{name} = {getattr(params, name)!r}  # {PARAM_UNITS[name]}")
    if bench:
        lines += [
            "",
            "# rotor lag [s], dead zone [N], encoder counts per rev, rate filter [s], friction [N m s/rad]",
            "[bench]",
        ] + [f"{k} = {v!r}" for k, v in bench.items()]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
