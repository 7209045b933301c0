"""What the loop samples each controller period: a core controller, or the thrust sliders.

Building a driver validates the configuration: a bad kind or gain raises
``RefusedChange`` naming it, before anything in the session changes.
"""

from __future__ import annotations

import numpy as np

from uotcs_core import Params
from uotcs_core.control import ControllerConfig, build_controller
from uotcs_core.simulation import Saturation

from .limits import RefusedChange
from .own_controller import OwnConfig

__all__ = ["build_driver", "default_config", "is_manual"]


class _Driver:
    """A core controller, or, with ``controller=None``, the manual thrust sliders: the
    controller interface (``reset()``, ``update(t, x, ref)``) either way. The loop sets
    ``manual`` (Ff, Fb) [N], the sliders' thrust, before it asks."""

    def __init__(self, controller=None):
        self.controller = controller
        self.manual = np.zeros(2)

    def reset(self) -> None:
        if self.controller is not None:
            self.controller.reset()

    def update(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        if self.controller is None:
            return np.array(self.manual, dtype=float)
        return self.controller.update(t, x, ref)


def is_manual(cfg) -> bool:
    # the operator's class (app.own_controller) is "manual" to the core, not to the lab
    return cfg is None or (cfg.elevation == "manual" and cfg.pitch == "manual" and not isinstance(cfg, OwnConfig))


def build_driver(params: Params, cfg, saturation: Saturation | None = None, initial_thrust: float = 0.0) -> _Driver:
    """Build (and reset) the controller of ``cfg`` for ``params``.

    ``cfg`` is a core ``ControllerConfig``, or ``None`` (or manual on both axes) for the
    two thrust sliders. The controller knows ``saturation`` for its anti-windup.
    ``initial_thrust`` (N per motor) presets the integrators to hold the current thrust,
    so that a controller rebuilt mid-run (new gain, new Lw) takes over without a bump.
    Building validates: a bad kind or gain raises RefusedChange naming it.
    """
    if is_manual(cfg):
        return _Driver(None)
    try:
        if isinstance(cfg, OwnConfig):  # uotcs-lab --controller FILE.py:Class (app.own_controller)
            ctrl = cfg.source.build(params, saturation, max(0.0, float(initial_thrust)))
            ctrl.reset()
            return _Driver(ctrl)
        ctrl = build_controller(params, cfg, saturation=saturation, initial_thrust=max(0.0, float(initial_thrust)))
    except (TypeError, ValueError) as exc:
        raise RefusedChange(f"controller not changed: {exc}") from None
    ctrl.reset()
    return _Driver(ctrl)


def default_config() -> ControllerConfig:
    """FLC on elevation and pitch with the paper's gains, travel free."""
    return ControllerConfig(elevation="flc", pitch="flc", travel="off")
