"""UOTCS Lab simulation core: the 3-DOF UOTCS helicopter model, its controllers and experiments.

Pure numerics (numpy, scipy, numba); never imports GUI code. Start with ``Params``,
``kinematics.frames``, ``dynamics.accelerations`` and ``simulation.simulate``.
"""

from .params import PARAM_NAMES, Params, load_params, save_params

__all__ = ["Params", "PARAM_NAMES", "load_params", "save_params"]
__version__ = "0.1.0"
