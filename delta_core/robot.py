"""Robot descriptions: immutable parameter sets, presets and YAML loading.

A description is data only (Pinocchio's *model*): geometry, masses, inertia,
joint limits, thresholds and the drive train. Algorithms take it explicitly.

Families
--------
``rus``  3RUS: rotary arm of length ``L1`` at ``A_i = (R, 0, 0)`` (leg frame),
         ``B_i = A_i + L1 (cos θ, 0, -sin θ)``; rod ``L2``.
``pus``  3PUS: vertical slider, ``B_i = (R, 0, -d)``; rod ``L2`` (the thesis's ``l``).

Frames follow theory §1: O at the base centre, z up, leg frame i is the base
frame turned by ``alpha[i]`` about z, the platform centre P hangs below.

Staicu's set (§3.4.1.3) is printed with the platform *above* the base plane
(z_P > 0): his z axis points along gravity.  We mirror it, ``z_ours = -z_Staicu``,
so every preset hangs below the base with gravity along -z; x, y, the α angles,
the arm angle convention and the torques are unchanged by that mirror.  The
``3rus-staicu`` reference path is stored already mirrored.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import DescriptionError, InputError, KinematicsError
from .kinematics import check_pose
from .kinematics.frames import FAMILIES as _FAMILY_MODULES
from .loading import parse_description, real_number, refuse_unknown_fields, shown
from .presets import preset_data
from .scenario import Scenario, scenario_from

FAMILIES = tuple(_FAMILY_MODULES)   # the registered kinematics families (kinematics.FAMILIES)


def _slender(m: float, L: float) -> tuple:
    """Inertia of a uniform slender bar about its CoM, x along the bar."""
    i = m * L * L / 12.0
    return ((0.0, 0.0, 0.0), (0.0, i, 0.0), (0.0, 0.0, i))


@dataclass(frozen=True)
class Drive:
    """Stepper drive train of one axis (theory §7); the same for the three axes.

    The source gives neither the gear ratio nor the lead-screw pitch; the
    defaults below are documented assumptions and every field is configurable.
    ``motor_torque_Nm`` is the motor's holding torque (the thesis prints
    "350 N·m"/"150 N·m", which can only be N·cm for these frame sizes).
    """

    steps_per_rev: int = 5000
    gear_ratio: float = 10.0          # motor turns per output turn (rotary)
    lead_m: float = 0.005             # slider travel per output turn (linear)
    motor_torque_Nm: float = 3.5
    safety_factor: float = 0.5        # usable fraction of the geared torque
    max_step_rate_hz: float = 250_000.0  # the 3PUS T = 1 s circle needs 212 kHz (5 mm lead)
    max_accel_steps_s2: float = 2.0e7

    def __post_init__(self):
        for name in ("gear_ratio", "lead_m", "motor_torque_Nm", "max_step_rate_hz",
                     "max_accel_steps_s2"):
            v = getattr(self, name)
            if not (real_number(v) and v > 0):
                raise DescriptionError(f"drive.{name}", f"must be a positive number, got {shown(v)}")
        spr = self.steps_per_rev
        if not (isinstance(spr, int) and not isinstance(spr, bool) and 0 < spr <= 10 ** 9):
            raise DescriptionError("drive.steps_per_rev", f"must be a positive integer (at most 1e9), got {shown(spr)}")
        if not (real_number(self.safety_factor) and 0 < self.safety_factor <= 1):
            raise DescriptionError("drive.safety_factor", f"must be in (0, 1], got {shown(self.safety_factor)}")


@dataclass(frozen=True)
class RobotDescription:
    """One Delta robot of family ``rus`` or ``pus`` (theory §1, Bảng 1.2/1.3/3.1).

    Lengths in m, masses in kg, inertia in kg·m² about the body's centre of
    mass in its own frame (arm: x along the arm; rod: x along the rod),
    angles in rad.  ``m2`` is the total mass of one parallelogram (both bars).
    ``joint_limits`` are (low, high) of the active joint: θ in rad (rus) or
    the slider's downward travel d in m (pus).
    """

    name: str
    family: str
    R: float
    r: float
    L2: float
    m1: float
    m2: float
    mp: float
    L1: float = 0.0
    alpha: tuple = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
    I1: tuple | None = None
    I2: tuple | None = None
    g: float = 9.81
    joint_limits: tuple = (-math.pi / 2, math.pi / 2)
    home: tuple = (0.0, 0.0, -0.5)
    # Conditioning thresholds (see kinematics.conditioning): a pose whose
    # active or passive Jacobian is worse than these is refused.
    max_cond_active: float = 1.0e3
    max_cond_passive: float = 1.0e3
    drive: Drive = field(default_factory=Drive)
    notes: str = ""
    # reference path, start point, disturbance and gain sets (delta_core.scenario); data about
    # how the robot is exercised, not the robot itself: left out of equality and hashing
    scenario: Scenario | None = field(default=None, compare=False)

    def __post_init__(self):
        src = self.name if isinstance(self.name, str) else None
        if not (isinstance(self.name, str) and self.name.strip() and len(self.name) <= 200):
            raise DescriptionError("name", f"must be a non-empty string of at most 200 characters, "
                                   f"got {shown(self.name)}")
        if not isinstance(self.notes, str):
            raise DescriptionError("notes", f"must be a string, got {shown(self.notes)}", src)
        if not (isinstance(self.family, str) and self.family in FAMILIES):
            raise DescriptionError("family", f"must be one of {FAMILIES}, got {shown(self.family)}", src)
        fam = _FAMILY_MODULES[self.family]
        for n in fam.LENGTH_FIELDS:
            v = getattr(self, n)
            if not _is_num(v) or v <= 0:
                raise DescriptionError(n, f"must be a positive length in m, got {shown(v)}", src)
        for n in ("m1", "m2", "mp"):
            v = getattr(self, n)
            if not _is_num(v) or v < 0:
                raise DescriptionError(n, f"must be a mass >= 0 kg, got {shown(v)}", src)
        if not _is_num(self.g) or self.g < 0:
            raise DescriptionError("g", f"must be >= 0, got {shown(self.g)}", src)
        a = _tuple_of(self.alpha, 3, "alpha", src)
        object.__setattr__(self, "alpha", a)
        lim = _tuple_of(self.joint_limits, 2, "joint_limits", src)
        if not lim[0] < lim[1]:
            raise DescriptionError("joint_limits", f"low must be below high, got {lim}", src)
        object.__setattr__(self, "joint_limits", lim)
        object.__setattr__(self, "home", _tuple_of(self.home, 3, "home", src))
        I1 = _slender(self.m1, fam.actuator_length(self)) if self.I1 is None else self.I1
        I2 = _slender(self.m2, self.L2) if self.I2 is None else self.I2
        object.__setattr__(self, "I1", _inertia(I1, "I1", src))
        object.__setattr__(self, "I2", _inertia(I2, "I2", src))
        for n in ("max_cond_active", "max_cond_passive"):
            v = getattr(self, n)
            if not _is_num(v) or v <= 1:
                raise DescriptionError(n, f"must be a number > 1, got {shown(v)}", src)
        if isinstance(self.drive, Mapping):
            object.__setattr__(self, "drive", _drive_from(self.drive, src))
        elif not isinstance(self.drive, Drive):
            raise DescriptionError("drive", f"must be a mapping of drive fields, got {shown(self.drive)}", src)
        if self.scenario is not None:
            object.__setattr__(self, "scenario", scenario_from(self.scenario, src))
        # A description whose home pose is unreachable is useless: refuse it now.
        try:
            check_pose(self, np.asarray(self.home, dtype=float))
        except KinematicsError as exc:
            raise DescriptionError("home", f"is not a usable pose: {exc}", src) from None

    # convenience views (derived, never stored twice)
    @property
    def kinematics(self):
        """The family module (``kinematics.rus`` / ``pus``): names, units, elbow, leg IK, actuator body."""
        return _FAMILY_MODULES[self.family]

    @property
    def joint_names(self) -> tuple:
        return self.kinematics.JOINT_NAMES

    @property
    def joint_unit(self) -> str:
        return self.kinematics.JOINT_UNIT

    @property
    def effort_unit(self) -> str:
        """Unit of the actuator effort: N·m (torque, rotary) or N (force, linear)."""
        return self.kinematics.EFFORT_UNIT

    @property
    def I1_array(self) -> np.ndarray:
        return np.array(self.I1, dtype=float)

    @property
    def I2_array(self) -> np.ndarray:
        return np.array(self.I2, dtype=float)

    def with_(self, **changes) -> "RobotDescription":
        """A copy with some fields changed (re-validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["drive"] = {f.name: getattr(self.drive, f.name) for f in fields(Drive)}
        d["alpha"] = list(self.alpha)
        d["joint_limits"] = list(self.joint_limits)
        d["home"] = list(self.home)
        d["I1"] = [list(row) for row in self.I1]
        d["I2"] = [list(row) for row in self.I2]
        if self.scenario is None:
            del d["scenario"]
        else:
            d["scenario"] = self.scenario.to_dict()
        return d


def _is_num(v) -> bool:
    return real_number(v)


def _is_list(v) -> bool:
    """A list of values: a list, tuple or 1-D array, never a string ("024" is not (0, 2, 4))."""
    return isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim == 1)


def _tuple_of(v, n, name, src) -> tuple:
    if not _is_list(v):
        raise DescriptionError(name, f"must be a list of {n} numbers, got {shown(v)}", src)
    if len(v) != n:
        raise DescriptionError(name, f"must be a list of {n} numbers, got {len(v)} items", src)
    for i, x in enumerate(v):
        if not real_number(x):
            raise DescriptionError(name, f"item {i + 1} must be a finite number, got {shown(x)}", src)
    return tuple(float(x) for x in v)


def _inertia(v, name, src) -> tuple:
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not (_is_list(v) and len(v) == 3):
        raise DescriptionError(name, f"must be a 3x3 matrix or 3 diagonal entries, got {shown(v)}", src)
    if all(_is_list(row) for row in v):
        if not all(len(row) == 3 for row in v):
            raise DescriptionError(name, "must be a 3x3 matrix or 3 diagonal entries", src)
        entries = [x for row in v for x in row]
    else:
        entries = list(v)
    if not all(real_number(x) for x in entries):
        raise DescriptionError(name, "entries must be finite numbers", src)
    a = np.array(v, dtype=float)
    if a.shape == (3,):
        a = np.diag(a)
    if not np.allclose(a, a.T, atol=1e-12):
        raise DescriptionError(name, "must be symmetric", src)
    if np.min(np.linalg.eigvalsh(a)) < -1e-12:
        raise DescriptionError(name, "must be positive semi-definite", src)
    return tuple(tuple(float(x) for x in row) for row in a)


def _drive_from(d: Mapping, src) -> Drive:
    refuse_unknown_fields(Drive, d, "drive.", src)
    try:
        return Drive(**d)
    except TypeError as exc:
        raise DescriptionError("drive", str(exc), src) from None


TAU = 2.0 * math.pi


def _presets() -> dict:
    """The four parameter sets of theory §1 with their scenarios (``delta_core.presets``, built on demand)."""
    return preset_data()


def scenario_of(desc) -> Scenario:
    """The description's scenario, its disturbance and gain sets completed from its family's built robot.

    A description without a scenario (a user's file) keeps no path and no start
    point (``trajectory.reference`` then gives a circle about the home pose).
    """
    own = desc.scenario if desc.scenario is not None else Scenario()
    if own.disturbance is not None and own.gains is not None:
        return own
    built = preset_data()[desc.kinematics.BUILT_ROBOT]["scenario"]
    return own.completed(scenario_from(built))


def preset_names() -> tuple:
    return tuple(_presets())


def from_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> RobotDescription:
    """Build a description from a plain mapping (a parsed YAML/TOML file)."""
    if not isinstance(data, Mapping):
        raise DescriptionError("<root>", "must be a mapping of field names to values", source)
    refuse_unknown_fields(RobotDescription, data, "", source)
    for k in ("name", "family", "R", "r", "L2", "m1", "m2", "mp"):
        if k not in data:
            raise DescriptionError(k, "is required", source)
    fam = _FAMILY_MODULES.get(data["family"]) if isinstance(data.get("family"), str) else None
    for k in () if fam is None else fam.LENGTH_FIELDS:
        if k not in data:
            raise DescriptionError(k, f"is required for family '{data['family']}'", source)
    kw = dict(data)
    try:
        desc = RobotDescription(**kw)
    except DescriptionError as exc:
        if exc.source != source:
            raise DescriptionError(exc.field, exc.reason, source) from None
        raise
    return desc


def load_robot(name_or_path: str | Path) -> RobotDescription:
    """A preset by name (``3rus``, ``3pus``, ``3rus-li-xu``, ``3rus-staicu``) or a YAML/TOML file."""
    presets = _presets()
    key = str(name_or_path)
    if key in presets:
        return RobotDescription(**presets[key])
    if "\0" in key or not key.strip():
        raise DescriptionError("robot", f"{shown(key)} is neither a preset {tuple(presets)} nor a file name")
    path = Path(key)
    if not os.path.lexists(path):
        raise DescriptionError("robot", f"'{key}' is neither a preset {tuple(presets)} nor an existing file")
    try:
        data = parse_description(path)   # regular files only, bounded, strict YAML/TOML
    except InputError as exc:
        raise DescriptionError("<file>", exc.reason, str(path)) from None
    if isinstance(data, Mapping) and "preset" in data:
        # ``preset: 3rus`` plus overrides
        name = data["preset"]
        base = presets.get(name) if isinstance(name, str) else None
        if base is None:
            raise DescriptionError("preset", f"unknown preset {shown(name)} (presets: {tuple(presets)})",
                                   str(path))
        merged = dict(base)
        if data.get("name", base["name"]) != base["name"]:
            # another robot built on the preset: the preset's scenario is not its own
            merged.pop("scenario", None)
        merged.update({k: v for k, v in data.items() if k != "preset"})
        data = merged
    return from_mapping(data, str(path))
