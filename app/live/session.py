"""One browser tab's simulation: what its student asked for, what the loop made of it,
and where it is shown.

A :class:`Session` is two objects and their tab:

* ``inputs`` -- :class:`app.inputs.StudentInputs`, written by GUI callbacks (validated,
  versioned, under its one lock) and read by anyone as a snapshot;
* ``run`` -- :class:`app.run_state.RunState`, the helicopters, clock and record, owned by
  the loop thread (``app.loop``) once the session is registered with it;
* ``client`` and ``view`` -- the viser tab and what the loop pushes to it (a
  :class:`View`; None for a headless session or once the tab has closed).

When the tab closes, ``Lab`` calls :meth:`Session.close`: the loop stops drawing it and
the parts that hold much (the Studio's runs) let go at once; the rest goes with the
lab's next collection of closed tabs (``app.memory``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from uotcs_core import Params

from .inputs import DEFAULT_CONFIG, StudentInputs, initial_values
from ..logs import session_log
from .run_state import RunState

__all__ = ["Session", "View"]


@runtime_checkable
class View(Protocol):
    """What the loop drives in a tab, each at its own rate, all on the loop thread.

    Each call must return quickly and never block on a GUI thread: a view that is busy
    (e.g. rebuilding meshes) skips that beat.
    """

    def push_scene(self) -> None:
        """Pose the helicopter(s) from the session's run state (~40 Hz)."""

    def push_plots(self) -> None:
        """Charts, metrics and the status line (~10 Hz)."""

    def push_lesson(self) -> None:
        """Lesson progress and outcomes; widgets follow changes made by code (~2 Hz)."""

    def push_inside(self) -> None:
        """The Inside tab's live blocks: equations, surface marker (~2 Hz)."""


class Session:
    """One tab's inputs, run state, client and view (see the module docstring).

    Parameters
    ----------
    dt : float
        Simulator step in s (the loop's fixed RK4 step).
    params : Params, optional
        First-model parameters to start from (default: the calibrated ``Params()``).
    client : optional
        The viser ``ClientHandle`` (``None`` in tests and benchmarks).
    config : ControllerConfig or None, optional
        Controller of the main helicopter (``None``: manual thrust; default: FLC).
    seed : int, optional
        Seed of the sensor-noise generator (for reproducible tests).
    """

    def __init__(
        self, dt: float, *, params: Params | None = None, client=None, config=DEFAULT_CONFIG, seed: int | None = None
    ):
        values = initial_values(params, config)
        self.run = RunState(dt, values, seed)
        self.inputs = StudentInputs(values, thrust_now=self.run.held_thrust)
        self.client = client
        self.view: View | None = None  # set by app.main once the tab is built
        self.instructor = False  # set by app.instructor once this tab entered the token
        self.display_name = ""  # the name its student typed (app.panels.name; "" = none)
        self.realtime_note: str | None = None  # set by the loop while it falls behind real time (app.guards)
        self.log = session_log(client)
        self.closed = False  # set by close() when the tab has gone

    def close(self) -> None:
        """The tab closed: the loop stops drawing (and refreshing) it at once, and each of
        its panels that keeps something large lets it go (a ``release()`` method: the
        Studio's runs, designs and analysis), without waiting for the garbage collector
        to find the tab's widgets and callbacks, which point at each other."""
        view, self.view = self.view, None
        self.closed = True
        for part in list((getattr(view, "handles", None) or {}).values()):
            release = getattr(part, "release", None)
            if callable(release):
                try:
                    release()
                except Exception:  # one panel's bug must not keep the others' memory
                    self.log.exception("a closed tab's panel could not let go of its data")
