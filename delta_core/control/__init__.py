"""Joint-space controllers on the mixed-coordinate ODE (theory §6)."""
from __future__ import annotations

from ..errors import InputError
from .base import Controller, JointMeasurement, JointTarget  # noqa: F401
from .computed_torque import PD, PID
from .gains import GAIN_TYPES, gain_set_names, load_gains  # noqa: F401
from .rbf_sliding_mode import RBFSlidingMode
from .sliding_mode import SlidingMode

REGISTRY = {"pd": PD, "pid": PID, "smc": SlidingMode, "rbf-smc": RBFSlidingMode}
CONTROLLERS = tuple(REGISTRY)


def make_controller(name: str, desc, design_model: int = 1, gains="text") -> Controller:
    """A controller by name: ``pd``, ``pid``, ``smc`` or ``rbf-smc``."""
    try:
        cls = REGISTRY[name]
    except KeyError:
        raise InputError("controller", f"must be one of {CONTROLLERS}, got {name!r}") from None
    return cls(desc, design_model, gains)
