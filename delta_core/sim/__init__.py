"""Simulation: the plant (forward dynamics) and closed-loop runs (theory §5, §6)."""
from .closed_loop import SimulationResult, default_start, desired_joints, simulate  # noqa: F401
from .plant import Plant, PlantState, spec_disturbance  # noqa: F401
