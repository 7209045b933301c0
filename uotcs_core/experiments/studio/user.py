"""Your own controller: the interface every controller of the simulator has, and the
loader that flies a student's class from a file (``uotcs test T --controller FILE.py:Class``).

The interface is the one the built-in controllers use (``simulation.simulate``)::

    class MyController:
        period = 0.01                      # s: sampled every period (a multiple of 2 ms, at most 0.1 s)

        def __init__(self, params, saturation, initial_thrust):   # any of these names, or none
            ...
        def reset(self):                   # called once before every run
            ...
        def update(self, t, x, ref):       # every period
            # t   time [s]
            # x   (travel, elevation, pitch, their rates) [rad, rad/s], as the sensors see it
            # ref setpoints (travel, elevation, pitch) [rad]; NaN = no setpoint on that axis
            return Ff, Fb                  # front and back thrust [N], before the saturation

``__init__`` is called with the keyword arguments it names among ``params`` (the rig's
``Params``), ``saturation`` (``Saturation``: the thrust limits the rig will clip to) and
``initial_thrust`` (N per motor of a held start, 0 from rest). The file is run with
``importlib`` as a module of its own: it may import numpy, scipy and ``uotcs_core``.

Anything wrong — no such file, a syntax error, an exception while it loads, no such
class, a missing method, a bad ``period``, an exception in ``update`` or a wrong return
value — is a :class:`ControllerFileError` naming the file and what is wrong (the CLI
prints it as one line). Running a file runs its code with your rights: the browser lab,
shared by a class, never runs code sent from a browser (docs/studio.md).
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...signals import DEFAULT_DT

__all__ = ["ControllerFileError", "UserSpec", "UserController", "load_user_spec", "CONSTRUCTOR_ARGS"]

CONSTRUCTOR_ARGS = ("params", "saturation", "initial_thrust")
_MAX_PERIOD = 0.1


class ControllerFileError(ValueError):
    """A student's controller cannot be used; the message names the file and the problem."""


def _where(exc: BaseException, path: str) -> str:
    """' (line N)' of the deepest frame in the student's file, if any."""
    lines = [f.lineno for f in traceback.extract_tb(exc.__traceback__) if Path(f.filename) == Path(path)]
    if isinstance(exc, SyntaxError) and exc.lineno:
        lines.append(exc.lineno)
    return f" (line {lines[-1]})" if lines else ""


def _explain(exc: BaseException, path: str) -> str:
    text = str(exc.msg if isinstance(exc, SyntaxError) else exc) or "(no message)"
    return f"{type(exc).__name__}: {text}{_where(exc, path)}"


@dataclass(frozen=True)
class UserSpec:
    """A student's controller class and where it came from (``source`` is the file)."""

    cls: type
    source: str
    name: str

    @property
    def label(self) -> str:
        return f"{Path(self.source).name}:{self.name}"

    def build(self, params, saturation, initial_thrust=0.0) -> "UserController":
        """An instance for one run, wrapped so that its mistakes name the file."""
        try:
            sig = inspect.signature(self.cls)
        except (TypeError, ValueError):
            sig = None
        given = {"params": params, "saturation": saturation, "initial_thrust": initial_thrust}
        kwargs = {}
        if sig is not None:
            takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
            for name, p in sig.parameters.items():
                if name in given:
                    kwargs[name] = given[name]
                elif p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                    raise ControllerFileError(
                        f"{self.source}: {self.name}() needs an argument {name!r}; a controller is built as "
                        f"{self.name}(" + ", ".join(f"{a}=…" for a in CONSTRUCTOR_ARGS) + ") and may take any "
                        "of these, or none"
                    )
            if takes_any:
                kwargs = given
        try:
            obj = self.cls(**kwargs)
        except ControllerFileError:
            raise
        except Exception as exc:
            raise ControllerFileError(f"{self.source}: {self.name}() raised {_explain(exc, self.source)}") from None
        return UserController(obj, self)


class UserController:
    """A student's controller behind the simulator's interface: checks the period and
    every command, and turns an exception into a ControllerFileError naming the file."""

    def __init__(self, obj, spec: UserSpec):
        self.obj, self.spec = obj, spec
        for method in ("reset", "update"):
            if not callable(getattr(obj, method, None)):
                raise ControllerFileError(
                    f"{spec.source}: {spec.name} has no method {method}(); a controller needs "
                    "period, reset() and update(t, x, ref) -> (Ff, Fb)"
                )
        period = getattr(obj, "period", None)
        ok = isinstance(period, (int, float)) and not isinstance(period, bool) and math.isfinite(period)
        steps = period / DEFAULT_DT if ok else 0.0
        if not ok or not 0 < period <= _MAX_PERIOD or abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ControllerFileError(
                f"{spec.source}: {spec.name}.period = {period!r}: it must be the sample period "
                f"in s, a multiple of {DEFAULT_DT * 1000:g} ms from {DEFAULT_DT:g} to "
                f"{_MAX_PERIOD:g} s (e.g. 0.01)"
            )
        self.period = float(period)

    def _call(self, method: str, *args):
        try:
            return getattr(self.obj, method)(*args)
        except Exception as exc:
            raise ControllerFileError(
                f"{self.spec.source}: {self.spec.name}.{method}() raised {_explain(exc, self.spec.source)}"
            ) from None

    def reset(self) -> None:
        self._call("reset")

    def update(self, t, x, ref) -> np.ndarray:
        out = self._call("update", float(t), np.array(x, dtype=float), np.array(ref, dtype=float))
        try:
            u = np.asarray(out, dtype=float).reshape(2)
        except (TypeError, ValueError):
            u = None
        if u is None or not np.all(np.isfinite(u)):
            raise ControllerFileError(
                f"{self.spec.source}: {self.spec.name}.update() returned {out!r} at t = "
                f"{float(t):.3f} s; it must return (Ff, Fb): two finite thrusts in N"
            )
        return u


def load_user_spec(text: str) -> UserSpec:
    """``"path/to/file.py:ClassName"`` loaded with importlib; ControllerFileError if it cannot be."""
    path_text, sep, name = text.rpartition(":")
    if not sep or not path_text.endswith(".py") or not name.isidentifier():
        raise ControllerFileError(f"{text}: give FILE.py:ClassName, e.g. examples/my_controller.py:MyController")
    path = Path(path_text).expanduser()
    if not path.is_file():
        raise ControllerFileError(f"{path_text}: no such file" if not path.exists() else f"{path_text}: not a file")
    module_name = f"uotcs_user_controller_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py file always has a loader
        raise ControllerFileError(f"{path_text}: cannot be loaded as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # dataclasses and pickling look the module up here
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a syntax error, a failed import, an exception at the top level
        sys.modules.pop(module_name, None)
        raise ControllerFileError(f"{path_text}: the file does not load: {_explain(exc, str(path))}") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        classes = sorted(n for n, v in vars(module).items() if isinstance(v, type) and v.__module__ == module_name)
        what = "no class" if cls is None else f"{name} is a {type(cls).__name__}, not a class; no class"
        raise ControllerFileError(
            f"{path_text}: {what} {name!r} in the file; classes there: {', '.join(classes) or '(none)'}"
        )
    return UserSpec(cls, str(path), name)
