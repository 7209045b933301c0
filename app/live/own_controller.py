"""The operator's own controller class in the lab: ``uotcs-lab --controller FILE.py:ClassName``.

Only the operator names the file, on the command line; nothing a browser sends is ever
loaded or run (docs/studio.md, "Safety"). The class appears as the controller kind
"own: ClassName" in every tab's Controller tab, and the studio runs it like any kind.

The file is loaded again when it changes (modification time or size):

* before every build of a controller from it (choosing the kind, a reset, a studio run);
* for a rig flying it, the loop's samples look at the file's ``stat`` at most every
  ``RELOAD_CHECK_S`` of wall time; the loading itself runs on the studio's worker pool
  (``studio_jobs``), never on the loop, and the rig takes the new class at its next
  sample once it has loaded.

A file that does not load (a syntax error, an exception at import, no such class) is
logged and shown to the lab's tabs as a notification; rigs keep flying the class that
loaded last, and choosing the kind says why it is not available.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np

from uotcs_core.control import ControllerConfig
from uotcs_core.experiments.studio.user import ControllerFileError, UserSpec, load_user_spec

from ..logs import LOG

__all__ = ["OwnController", "OwnConfig", "OwnLive", "RELOAD_CHECK_S", "own_label", "controller_flag_problem"]

RELOAD_CHECK_S = 1.0  # s of wall time between two looks at the file from a flying rig


class OwnConfig(ControllerConfig):
    """The ControllerConfig of the operator's class.

    To the rest of the lab it is a config with both axes "manual" (no core law, no gains)
    and the class's ``period``; ``source`` (a class attribute of each lab's own subclass,
    see ``OwnController.config``) is what ``drivers.build_driver`` builds from. A subclass
    rather than a field keeps ``dataclasses.replace`` and the inputs' field-by-field
    comparison working on it unchanged.
    """

    source = None  # the OwnController, set on the per-lab subclass


def controller_flag_problem(text: str) -> str | None:
    """What is wrong with ``--controller TEXT`` before anything loads (None: nothing): the
    form FILE.py:ClassName and an existing file. What the file does when it loads is
    found later and never stops the lab."""
    path_text, sep, name = text.rpartition(":")
    if not sep or not path_text.endswith(".py") or not name.isidentifier():
        return f"--controller {text!r}: give FILE.py:ClassName, e.g. examples/policy_controller.py:TrainedPolicy"
    if not Path(path_text).expanduser().is_file():
        return f"--controller {text!r}: no such file {path_text!r}"
    return None


def own_label(name: str) -> str:
    """The kind's label in dropdowns and run lists, e.g. 'own: TrainedPolicy'."""
    return f"own: {name}"


class OwnController:
    """One ``FILE.py:ClassName`` of the operator, loaded now and again whenever it changes.

    ``notify(title, text)`` is called (from whichever thread noticed) when a reload fails
    or succeeds, to tell the lab's tabs; it must not block.
    """

    def __init__(self, text: str, notify=None):
        path_text, _, name = text.rpartition(":")
        self.text, self.path, self.name = text, Path(path_text).expanduser(), name
        self.label = own_label(name)
        self.notify = notify or (lambda title, body: None)
        self._lock = threading.Lock()
        self.spec: UserSpec | None = None
        self.error: str | None = None
        self.generation = 0  # +1 at every successful load: flying rigs rebuild from it
        self._stamp = None
        self._reloading = False
        self._checked = 0.0
        self._config_cls = type(f"OwnConfig_{name}", (OwnConfig,), {"source": self})
        self.reload()

    # ------------------------------------------------------------------ the file
    def _file_stamp(self):
        try:
            st = os.stat(self.path)
        except OSError:
            return None
        return st.st_mtime_ns, st.st_size

    def changed(self) -> bool:
        """Whether the file differs from the one loaded last (or never loaded)."""
        return self._file_stamp() != self._stamp

    def reload(self) -> bool:
        """Load the file now (the caller's thread); True if the class is usable. A failure
        keeps the previous class and sets ``error`` (logged; the tabs are told)."""
        with self._lock:
            stamp = self._file_stamp()
            try:
                spec = load_user_spec(self.text)
            except ControllerFileError as exc:
                first = self.error != str(exc)
                self.error, self._stamp = str(exc), stamp
                if first:
                    LOG.error("--controller %s: %s", self.text, exc)
                    self.notify(f"Controller file not loaded: {self.name}", str(exc))
                return False
            had = self.spec is not None
            self.spec, self.error, self._stamp = spec, None, stamp
            self.generation += 1
        if had:
            LOG.info("--controller %s: reloaded (the file changed)", self.text)
            self.notify(
                f"Controller {self.name} reloaded",
                f"{self.path.name} changed; rigs flying it now fly the new version from their next sample",
            )
        return True

    def current(self) -> UserSpec:
        """The class, reloaded first if the file changed; ControllerFileError if none loads."""
        if self.changed():
            self.reload()
        if self.spec is None:
            raise ControllerFileError(self.error or f"{self.text}: not loaded")
        return self.spec

    def check_soon(self) -> None:
        """From the loop: look at the file at most every RELOAD_CHECK_S; if it changed,
        reload it on the studio's worker pool (never on the caller's thread)."""
        now = time.monotonic()
        if now - self._checked < RELOAD_CHECK_S or self._reloading:
            return
        self._checked = now
        if not self.changed():
            return
        from ..studio.jobs import submit

        self._reloading = True

        def job():
            try:
                self.reload()
            finally:
                self._reloading = False

        submit(job)

    # ------------------------------------------------------------------ what the lab builds
    def config(self) -> OwnConfig:
        """The config that flies this class (its ``period``; ControllerFileError if it
        does not load)."""
        spec = self.current()
        period = getattr(spec.cls, "period", None)
        try:
            return self._config_cls(elevation="manual", pitch="manual", travel="off", period=float(period))
        except (TypeError, ValueError):
            raise ControllerFileError(
                f"{self.text}: {self.name}.period = {period!r}: give the sample period in "
                "s as a class attribute, e.g. period = 0.01"
            ) from None

    def build(self, params, saturation, initial_thrust: float = 0.0) -> "OwnLive":
        """A controller for one rig (ControllerFileError naming the file if it cannot be)."""
        return OwnLive(self, params, saturation, initial_thrust)


class OwnLive:
    """The operator's class flying one rig: the simulator's interface, the class behind
    ``studio_user.UserController`` (which checks every command), swapped for the new
    version after a reload."""

    def __init__(self, source: OwnController, params, saturation, initial_thrust: float):
        self.source, self.params, self.saturation = source, params, saturation
        self.generation = source.generation
        self.inner = source.current().build(params, saturation, initial_thrust)
        self.period = self.inner.period
        self._last = np.zeros(2)

    def reset(self) -> None:
        self.inner.reset()

    def update(self, t, x, ref) -> np.ndarray:
        self.source.check_soon()
        if self.source.generation != self.generation:
            self._take_new_version()
        self._last = self.inner.update(t, x, ref)
        return self._last

    def _take_new_version(self) -> None:
        self.generation = self.source.generation
        try:
            new = self.source.spec.build(self.params, self.saturation, float(np.mean(self._last)))
            new.reset()
        except ControllerFileError as exc:  # keep flying the old one; say why once
            LOG.error("--controller %s: the new version cannot fly: %s", self.source.text, exc)
            self.source.notify(f"Controller {self.source.name} not swapped", str(exc))
            return
        if abs(new.period - self.period) > 1e-12:
            self.source.notify(
                f"Controller {self.source.name} not swapped",
                f"its period changed ({self.period:g} -> {new.period:g} s): choose the kind again",
            )
            return
        self.inner = new
