"""A study: which closed-loop runs to make (frozen, validated; errors name the field).

A study spec is YAML::

    robot: 3rus                 # preset name or description file
    period: 1.0                 # of the robot's reference path (trajectory.reference)
    duration: 2.0               # s per run
    t_from: 1.0                 # errors are taken over t >= t_from
    rate: 1000                  # control rate [Hz]
    seed: 1                     # every run's numbers follow from (seed, row)
    samples: 8                  # Monte Carlo draws per grid cell
    torque_limit: 17.5          # actuator saturation [N·m or N] (null: none)
    diverge_error: 0.2          # a run whose platform error exceeds this [m] diverged
    controller: smc
    design_model: 2
    gains: tuned                # text | code | tuned | FILE.yaml | {k_pd: .., ...}
    uncertainty:                # each: a number (fixed) or [lo, hi] (uniform)
      mass: 0.2                 # per-body mass factor 1 ± 0.2 (arm, rod, platform)
      inertia: same             # per-body inertia factor: 'same' as the mass factor, or 1 ± x
      payload: [0.0, 0.2]       # kg on the platform
      viscous: [0.0, 0.05]      # b per joint [N·m·s/rad]
      coulomb: [0.0, 0.1]       # f_c per joint [N·m]
      noise_q: 1.0e-4           # measurement noise std on q [rad]
      noise_dq: 1.0e-3          # ... on q̇ [rad/s]
      delay: false              # the controller sees the previous tick's measurement
      disturbance: [0.0, 1.0]   # × the thesis's d(t)
      scale: 1.0                # plant M, C, g × scale (the thesis's 1.2)
    grid:                       # the product of these lists, each cell run `samples` times
      controller: [pd, smc]
      uncertainty.mass: [0.05, 0.1, 0.2]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from ..errors import InputError

CONTROLLERS = ("pd", "pid", "smc", "rbf-smc")
GAIN_SETS = ("text", "code", "tuned")
TOP_AXES = ("controller", "design_model", "gains", "rate")


class SpecError(InputError):
    """A study spec has a bad field; ``what`` is the field's dotted path."""

    def __init__(self, field_path: str, reason: str, source: str | None = None):
        super().__init__(f"{source}: {field_path}" if source else field_path, reason)
        self.field = field_path


@dataclass(frozen=True)
class Dist:
    """A fixed value (lo == hi) or a uniform distribution on [lo, hi]."""

    lo: float
    hi: float

    def draw(self, rng) -> float:
        # always one draw, so that a fixed value does not shift the other draws of the row
        u = rng.random()
        return self.lo if self.lo == self.hi else self.lo + (self.hi - self.lo) * u

    @property
    def size(self) -> float:
        return self.hi - self.lo

    def label(self) -> str:
        return f"{self.lo:g}" if self.lo == self.hi else f"[{self.lo:g}, {self.hi:g}]"


def _number(path, v, lo=None, hi=None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(path, f"must be a finite number, got {v!r}")
    if lo is not None and v < lo:
        raise SpecError(path, f"must be >= {lo:g}, got {v!r}")
    if hi is not None and v > hi:
        raise SpecError(path, f"must be <= {hi:g}, got {v!r}")
    return float(v)


def _dist(path, v, lo=0.0, hi=None) -> Dist:
    if isinstance(v, Dist):
        return v
    if isinstance(v, (list, tuple)):
        if len(v) != 2:
            raise SpecError(path, f"a range must be [lo, hi], got {v!r}")
        a, b = (_number(path, x, lo, hi) for x in v)
        if b < a:
            raise SpecError(path, f"range [lo, hi] needs lo <= hi, got {v!r}")
        return Dist(a, b)
    x = _number(path, v, lo, hi)
    return Dist(x, x)


@dataclass(frozen=True)
class Uncertainty:
    """The spread of plants (see the module docstring for units and meaning)."""

    mass: float = 0.0
    inertia: float | None = None       # None: the same factor as the body's mass
    payload: Dist = Dist(0.0, 0.0)
    viscous: Dist = Dist(0.0, 0.0)
    coulomb: Dist = Dist(0.0, 0.0)
    noise_q: Dist = Dist(0.0, 0.0)
    noise_dq: Dist = Dist(0.0, 0.0)
    delay: bool = False
    disturbance: Dist = Dist(0.0, 0.0)
    scale: Dist = Dist(1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "mass", _number("uncertainty.mass", self.mass, 0.0, 0.9))
        if self.inertia is not None and self.inertia != "same":
            object.__setattr__(self, "inertia", _number("uncertainty.inertia", self.inertia, 0.0, 0.9))
        elif self.inertia == "same":
            object.__setattr__(self, "inertia", None)
        for n in ("payload", "viscous", "coulomb", "noise_q", "noise_dq", "disturbance"):
            object.__setattr__(self, n, _dist(f"uncertainty.{n}", getattr(self, n)))
        object.__setattr__(self, "scale", _dist("uncertainty.scale", self.scale, 1e-3))
        if not isinstance(self.delay, bool):
            raise SpecError("uncertainty.delay", f"must be true or false, got {self.delay!r}")


@dataclass(frozen=True)
class StudySpec:
    """A validated study (see the module docstring); ``desc`` is the resolved robot."""

    desc: Any
    robot: str = "3rus"
    period: float | None = None
    duration: float = 2.0
    t_from: float = 1.0
    rate: float = 1000.0
    seed: int = 0
    samples: int = 1
    torque_limit: float | None = None
    diverge_error: float = 0.2
    controller: str = "smc"
    design_model: int = 1
    gains: Any = "text"
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    grid: tuple = ()                   # ((axis, (values...)), ...)
    start: tuple | None = None
    name: str = "study"

    def __post_init__(self):
        chk = object.__setattr__
        chk(self, "duration", _number("duration", self.duration, 1e-6))
        chk(self, "t_from", _number("t_from", self.t_from, 0.0))
        if self.t_from > self.duration:
            raise SpecError("t_from", f"{self.t_from:g} s is after the end of the run ({self.duration:g} s)")
        chk(self, "rate", _number("rate", self.rate, 1.0))
        if self.period is not None:
            chk(self, "period", _number("period", self.period, 1e-6))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SpecError("seed", f"must be an integer >= 0, got {self.seed!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise SpecError("samples", f"must be an integer >= 1, got {self.samples!r}")
        if self.torque_limit is not None:
            chk(self, "torque_limit", _number("torque_limit", self.torque_limit, 1e-9))
        chk(self, "diverge_error", _number("diverge_error", self.diverge_error, 1e-9))
        _check_axis("controller", self.controller)
        _check_axis("design_model", self.design_model)
        _check_axis("gains", self.gains)
        if not isinstance(self.uncertainty, Uncertainty):
            raise SpecError("uncertainty", "must be a mapping")
        if self.start is not None:
            if len(self.start) != 3:
                raise SpecError("start", f"must be 3 numbers [x, y, z] in m, got {self.start!r}")
            chk(self, "start", tuple(_number("start", v) for v in self.start))
        if self.grid:
            bare = replace(self, grid=())      # validated cell by cell, without recursing into the grid
            for axis, values in self.grid:
                for i, v in enumerate(values):
                    apply_axis(bare, axis, v, f"grid.{axis}[{i}]")

    @property
    def cells(self) -> int:
        n = 1
        for _, values in self.grid:
            n *= len(values)
        return n

    @property
    def runs(self) -> int:
        return self.cells * self.samples

    def with_(self, **kw) -> "StudySpec":
        return replace(self, **kw)


def _check_axis(axis, v, where=None):
    where = where or axis
    if axis == "controller" and v not in CONTROLLERS:
        raise SpecError(where, f"must be one of {CONTROLLERS}, got {v!r}")
    if axis == "design_model" and v not in (1, 2):
        raise SpecError(where, f"must be 1 or 2, got {v!r}")
    if axis == "gains" and not isinstance(v, (Mapping, str, GainFile)):
        raise SpecError(where, f"must be a set name {GAIN_SETS}, a file or a mapping, got {v!r}")
    if axis == "rate":
        _number(where, v, 1.0)


def apply_axis(spec: StudySpec, axis: str, value, where: str | None = None) -> StudySpec:
    """The spec with one grid axis set to ``value`` (validated)."""
    where = where or axis
    if axis in TOP_AXES:
        _check_axis(axis, value, where)
        return replace(spec, **{axis: float(value) if axis == "rate" else value})
    if axis.startswith("uncertainty."):
        name = axis.split(".", 1)[1]
        if name not in {f.name for f in fields(Uncertainty)}:
            raise SpecError(where, f"unknown uncertainty '{name}' (known: {[f.name for f in fields(Uncertainty)]})")
        try:
            return replace(spec, uncertainty=replace(spec.uncertainty, **{name: value}))
        except SpecError as exc:
            raise SpecError(where, exc.reason) from None
    raise SpecError(where, f"not a grid axis (axes: {TOP_AXES} or uncertainty.<name>)")


def _gains_value(v, source, base: Path):
    """A gain set name, or a file read now (workers of a remote cluster need not see it)."""
    if isinstance(v, str) and v not in GAIN_SETS:
        path = (base / v) if not Path(v).is_absolute() else Path(v)
        if not path.exists():
            raise SpecError("gains", f"'{v}' is neither a gain set {GAIN_SETS} nor a file", source)
        from ..errors import InputError
        from ..loading import parse_description
        try:        # regular files only, bounded, strict YAML (no aliases, duplicate keys): see loading.py
            data = parse_description(path)
        except InputError as exc:
            raise SpecError("gains", f"{path}: {exc.reason}", source) from None
        if not isinstance(data, Mapping):
            raise SpecError("gains", f"{path}: must be a mapping", source)
        return GainFile(path.name, tuple(sorted((k, _freeze(x)) for k, x in data.items())))
    return v


@dataclass(frozen=True)
class GainFile:
    """The content of a gains file (label + items), picklable and hashable."""

    label: str
    items: tuple

    def for_controller(self, controller: str) -> dict:
        data = {k: _thaw(v) for k, v in self.items}
        return data.get(controller, data) if isinstance(data.get(controller), Mapping) else data

    def __str__(self):
        return self.label


def _freeze(x):
    if isinstance(x, Mapping):
        return tuple(sorted((k, _freeze(v)) for k, v in x.items()))
    if isinstance(x, list):
        return ("__list__",) + tuple(_freeze(v) for v in x)
    return x


def _thaw(x):
    if isinstance(x, tuple) and x and x[0] == "__list__":
        return [_thaw(v) for v in x[1:]]
    if isinstance(x, tuple) and all(isinstance(v, tuple) and len(v) == 2 and isinstance(v[0], str) for v in x):
        return {k: _thaw(v) for k, v in x}
    return x


def gains_label(g) -> str:
    return g if isinstance(g, str) else (str(g) if isinstance(g, GainFile) else "custom")


SPEC_KEYS = {f.name for f in fields(StudySpec)} - {"desc"}


def spec_from_mapping(data: Mapping, source: str | None = None, base: Path = Path(".")) -> StudySpec:
    """Validate a parsed YAML mapping into a StudySpec (SpecError names the field)."""
    from ..errors import DeltaError
    from ..robot import load_robot

    if not isinstance(data, Mapping):
        raise SpecError("<root>", "must be a mapping of fields", source)
    for k in data:
        if k not in SPEC_KEYS:
            raise SpecError(str(k), f"unknown field (known: {sorted(SPEC_KEYS)})", source)
    kw = dict(data)
    robot = str(kw.get("robot", "3rus"))
    try:
        desc = load_robot(robot if Path(robot).is_absolute() or not (base / robot).exists() else base / robot)
    except DeltaError as exc:
        raise SpecError("robot", str(exc), source) from None
    unc = kw.pop("uncertainty", None) or {}
    if not isinstance(unc, Mapping):
        raise SpecError("uncertainty", "must be a mapping", source)
    known_u = {f.name for f in fields(Uncertainty)}
    for k in unc:
        if k not in known_u:
            raise SpecError(f"uncertainty.{k}", f"unknown field (known: {sorted(known_u)})", source)
    grid = kw.pop("grid", None) or {}
    if not isinstance(grid, Mapping):
        raise SpecError("grid", "must be a mapping of axis: [values]", source)
    g = []
    for axis, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SpecError(f"grid.{axis}", f"must be a non-empty list, got {values!r}", source)
        if axis == "gains":
            values = [_gains_value(v, source, base) for v in values]
        g.append((str(axis), tuple(values)))
        head = str(axis).split(".", 1)
        if (head[0] == "uncertainty" and len(head) == 2 and head[1] in unc) or (head[0] in TOP_AXES and head[0] in kw):
            raise SpecError(f"grid.{axis}", "is also given as a fixed value; give it in one place", source)
    if "gains" in kw:
        kw["gains"] = _gains_value(kw["gains"], source, base)
    if "start" in kw and kw["start"] is not None:
        if not isinstance(kw["start"], (list, tuple)):
            raise SpecError("start", f"must be 3 numbers [x, y, z] in m, got {kw['start']!r}", source)
        kw["start"] = tuple(kw["start"])
    try:
        return StudySpec(desc=desc, uncertainty=Uncertainty(**unc), grid=tuple(g), **kw)
    except SpecError as exc:
        if source:
            raise SpecError(exc.field, exc.reason, source) from None
        raise
    except TypeError as exc:
        raise SpecError("<root>", str(exc), source) from None


def load_spec(path) -> StudySpec:
    """Read and validate a study spec file."""
    from ..errors import InputError
    from ..loading import parse_description

    path = Path(path)
    if not path.exists():
        raise SpecError("spec", f"file '{path}' does not exist")
    try:        # regular files only, bounded, strict YAML (no aliases, duplicate keys): see loading.py
        data = parse_description(path)
    except InputError as exc:
        raise SpecError("<file>", exc.reason, str(path)) from None
    return spec_from_mapping(data, str(path), path.parent)
