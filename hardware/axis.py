"""Axis configuration: joint units <-> motor steps, limits, torque budget.

Built from the robot description's ``drive`` (delta_core.robot.Drive); every
field can be overridden.  Steps count in the joint's positive direction
(θ up / slider travel d down); ``dir_sign`` only tells the board how to drive
its DIR pin, so positions in steps and in joint units always agree in sign.

Conversion: x_steps = q · steps_per_unit, with
rotary  steps_per_unit = steps_per_rev · gear_ratio / 2π   (steps/rad)
linear  steps_per_unit = steps_per_rev / lead_m             (steps/m)
Torque (force) budget at the joint, ignoring gearbox/screw losses:
rotary  motor_torque · gear_ratio · safety_factor             (N·m)
linear  motor_torque · 2π / lead_m · safety_factor            (N)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import ConfigError
from .protocol import KIND_LINEAR, KIND_ROTARY, N_AXES

KINDS = ("rotary", "linear")


@dataclass(frozen=True)
class AxisConfig:
    """One stepper axis (the three axes of a Delta robot are alike)."""

    kind: str = "rotary"
    steps_per_rev: int = 5000
    gear_ratio: float = 10.0          # motor turns per output turn (rotary)
    lead_m: float = 0.005             # output travel per motor turn (linear)
    dir_sign: int = 1
    min_steps: int = -(2 ** 31 - 1)     # int32 on the board, symmetric (protocol v2)
    max_steps: int = 2 ** 31 - 1
    max_step_rate_hz: float = 200_000.0
    max_accel_steps_s2: float = 2.0e7
    motor_torque_Nm: float = 3.5
    safety_factor: float = 0.5
    #: largest step rate the axis may jump to from rest (a stepper's start/stop or
    #: pull-in rate); None: not checked.  The board is at rest before and after a
    #: trajectory, so |dq(t0)| and |dq(t_end)| are velocity jumps.
    max_start_rate_hz: float | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ConfigError("kind", f"must be one of {KINDS}, got {self.kind!r}")
        if not (isinstance(self.steps_per_rev, int) and self.steps_per_rev > 0):
            raise ConfigError("steps_per_rev", f"must be a positive integer, got {self.steps_per_rev!r}")
        for n in ("gear_ratio", "lead_m", "max_step_rate_hz", "max_accel_steps_s2", "motor_torque_Nm"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(n, f"must be a positive number, got {v!r}")
        if self.dir_sign not in (1, -1):
            raise ConfigError("dir_sign", f"must be +1 or -1, got {self.dir_sign!r}")
        if not (isinstance(self.min_steps, int) and isinstance(self.max_steps, int)
                and self.min_steps < self.max_steps):
            raise ConfigError("min_steps/max_steps", f"need integers min < max, got "
                              f"{self.min_steps!r}, {self.max_steps!r}")
        v = self.max_start_rate_hz
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError("max_start_rate_hz", f"must be a positive number or None, got {v!r}")
        if not 0 < self.safety_factor <= 1:
            raise ConfigError("safety_factor", f"must be in (0, 1], got {self.safety_factor!r}")

    @property
    def kind_code(self) -> int:
        return KIND_ROTARY if self.kind == "rotary" else KIND_LINEAR

    @property
    def unit(self) -> str:
        return "rad" if self.kind == "rotary" else "m"

    @property
    def effort_unit(self) -> str:
        return "N·m" if self.kind == "rotary" else "N"

    @property
    def steps_per_unit(self) -> float:
        if self.kind == "rotary":
            return self.steps_per_rev * self.gear_ratio / (2.0 * math.pi)
        return self.steps_per_rev / self.lead_m

    @property
    def transmission(self) -> float:
        """Gear ratio (rotary) or lead in m (linear)."""
        return self.gear_ratio if self.kind == "rotary" else self.lead_m

    @property
    def torque_limit(self) -> float:
        """Usable joint torque (N·m) or force (N)."""
        if self.kind == "rotary":
            return self.motor_torque_Nm * self.gear_ratio * self.safety_factor
        return self.motor_torque_Nm * 2.0 * math.pi / self.lead_m * self.safety_factor

    def to_steps(self, q):
        """Continuous step position of joint value(s) q (not rounded)."""
        return np.asarray(q, dtype=float) * self.steps_per_unit

    def to_joint(self, steps):
        return np.asarray(steps, dtype=float) / self.steps_per_unit


@dataclass(frozen=True)
class BoardConfig:
    """The three axes plus the board-wide settings the host sends at configure."""

    axes: tuple = field(default_factory=lambda: (AxisConfig(),) * N_AXES)
    watchdog_s: float = 0.15
    max_early_s: float = 25e-6     # step times: never late, at most this early

    def __post_init__(self):
        axes = tuple(self.axes)
        if len(axes) != N_AXES or not all(isinstance(a, AxisConfig) for a in axes):
            raise ConfigError("axes", f"need {N_AXES} AxisConfig, got {self.axes!r}")
        object.__setattr__(self, "axes", axes)
        if not 0.01 <= self.watchdog_s <= 10.0:
            raise ConfigError("watchdog_s", f"must be in [0.01, 10] s, got {self.watchdog_s!r}")
        if not 1e-6 <= self.max_early_s <= 1e-2:
            raise ConfigError("max_early_s", f"must be in [1 µs, 10 ms], got {self.max_early_s!r}")

    @property
    def steps_per_unit(self) -> np.ndarray:
        return np.array([a.steps_per_unit for a in self.axes])

    @property
    def torque_limits(self) -> np.ndarray:
        return np.array([a.torque_limit for a in self.axes])

    @property
    def unit(self) -> str:
        return self.axes[0].unit

    def to_steps(self, q) -> np.ndarray:
        return np.asarray(q, dtype=float) * self.steps_per_unit

    def to_joint(self, steps) -> np.ndarray:
        return np.asarray(steps, dtype=float) / self.steps_per_unit

    def with_axes(self, **changes) -> "BoardConfig":
        """The same config with fields of every axis changed, e.g. max_step_rate_hz=250e3."""
        return replace(self, axes=tuple(replace(a, **changes) for a in self.axes))

    @classmethod
    def from_description(cls, desc, watchdog_s: float = 0.15, max_early_s: float = 25e-6,
                         **axis_overrides) -> "BoardConfig":
        """Axes of a robot description: drive fields, joint limits -> step limits."""
        d = desc.drive
        kind = desc.kinematics.ACTUATOR_KIND
        base = dict(kind=kind, steps_per_rev=d.steps_per_rev, gear_ratio=float(d.gear_ratio),
                    lead_m=float(d.lead_m), max_step_rate_hz=float(d.max_step_rate_hz),
                    max_accel_steps_s2=float(d.max_accel_steps_s2),
                    motor_torque_Nm=float(d.motor_torque_Nm), safety_factor=float(d.safety_factor))
        base.update(axis_overrides)
        probe = AxisConfig(**base)
        lo, hi = desc.joint_limits
        if "min_steps" not in axis_overrides:
            base["min_steps"] = math.ceil(lo * probe.steps_per_unit)
        if "max_steps" not in axis_overrides:
            base["max_steps"] = math.floor(hi * probe.steps_per_unit)
        ax = AxisConfig(**base)
        return cls(axes=(ax,) * N_AXES, watchdog_s=watchdog_s, max_early_s=max_early_s)
