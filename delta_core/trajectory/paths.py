"""Analytic platform paths with exact first and second derivatives.

Every path is a frozen dataclass with ``evaluate(t) -> (P, dP, ddP)``: for a
scalar t each is shape (3,), for an array t of shape (N,) each is (N, 3);
units m, m/s, m/s².  ``duration`` is the length of a finite path in seconds
(None for periodic or unbounded ones; finite paths hold their end point with
zero rates after it and their start point before 0).  Periodic paths also
carry ``period``.

Planar curves lie in the plane through ``center`` with unit normal
``normal`` (default +z).  The in-plane axes are e1 = the projection of the
base x axis onto the plane (the y axis if the normal is along x) and
e2 = normal × e1, and the curve runs counter-clockwise about the normal:
with the default normal, Circle(c, ρ, T) is c + ρ (cos 2πt/T, sin 2πt/T, 0);
with normal −z it runs clockwise seen from above, e1 = x, e2 = −y.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .timing import LimitedMove, QuinticScaling, _nonnegative, _positive

TAU = 2.0 * math.pi


def _vec3(name: str, v) -> np.ndarray:
    try:
        a = np.array(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(name, f"must be 3 numbers, got {v!r}") from None
    if a.shape != (3,):
        raise InputError(name, f"must be 3 numbers, got {v!r}")
    if not np.all(np.isfinite(a)):
        raise InputError(name, f"must be finite, got {v!r}")
    a.setflags(write=False)
    return a


def _tup3(name: str, v) -> tuple:
    """A validated 3-vector as a tuple of Python floats (readable reprs, hashable)."""
    return tuple(float(x) for x in _vec3(name, v))


def _number(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
            or not math.isfinite(v):
        raise InputError(name, f"must be a finite number, got {v!r}")
    return float(v)


def times(t):
    """(t as a 1-D float array, True if t was a scalar); refuses NaN/inf naming the sample."""
    a = np.asarray(t, dtype=float)
    scalar = a.ndim == 0
    if a.ndim > 1:
        raise InputError("t", f"must be a scalar or a 1-D array, got shape {a.shape}")
    a = np.atleast_1d(a)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputError("t", "contains a non-finite time", None if scalar else int(bad[0]))
    return a, scalar


def _out(P, dP, ddP, scalar):
    return (P[0], dP[0], ddP[0]) if scalar else (P, dP, ddP)


def plane_basis(normal) -> tuple:
    """(e1, e2, n): the in-plane axes and unit normal of a curve's plane (see the module docstring)."""
    n = _vec3("normal", normal)
    norm = float(np.linalg.norm(n))
    if norm == 0.0:
        raise InputError("normal", "must be a non-zero vector")
    n = n / norm
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - np.dot(ref, n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return e1, e2, n


def _ellipse(center, a, b, omega, phase, e1, e2, t):
    phi = omega * t + phase
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    rel = (a * c) * e1 + (b * s) * e2
    dP = omega * ((-a * s) * e1 + (b * c) * e2)
    return center + rel, dP, -(omega * omega) * rel


def _periodic_in_plane(path) -> None:
    """Validate the fields an ellipse, circle and helix share; derive the plane's basis (e1, e2, n)."""
    object.__setattr__(path, "center", _tup3("center", path.center))
    object.__setattr__(path, "period", _positive("period", path.period))
    object.__setattr__(path, "phase", _number("phase", path.phase))
    basis = plane_basis(path.normal)
    object.__setattr__(path, "normal", tuple(float(x) for x in basis[2]))
    object.__setattr__(path, "basis", basis)


class _Endless:
    """A periodic path: no duration of its own (``default_duration`` takes one period)."""

    duration = None


@dataclass(frozen=True)
class Ellipse(_Endless):
    """c + a cos φ e1 + b sin φ e2, φ = 2π t / period + phase (semi-axes a along e1, b along e2)."""

    center: tuple
    a: float
    b: float
    period: float
    phase: float = 0.0
    normal: tuple = (0.0, 0.0, 1.0)
    basis: tuple = field(init=False, repr=False, compare=False, default=None)  # (e1, e2, n), derived

    def __post_init__(self):
        object.__setattr__(self, "a", _positive("a", self.a))
        object.__setattr__(self, "b", _positive("b", self.b))
        _periodic_in_plane(self)

    def evaluate(self, t):
        tt, scalar = times(t)
        e1, e2, _ = self.basis
        return _out(*_ellipse(np.array(self.center), self.a, self.b, TAU / self.period,
                              self.phase, e1, e2, tt), scalar)


@dataclass(frozen=True)
class Circle(_Endless):
    """c + ρ (cos φ e1 + sin φ e2), φ = 2π t / period + phase."""

    center: tuple
    radius: float
    period: float
    phase: float = 0.0
    normal: tuple = (0.0, 0.0, 1.0)
    basis: tuple = field(init=False, repr=False, compare=False, default=None)  # (e1, e2, n), derived

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive("radius", self.radius))
        _periodic_in_plane(self)

    def evaluate(self, t):
        tt, scalar = times(t)
        e1, e2, _ = self.basis
        r = self.radius
        return _out(*_ellipse(np.array(self.center), r, r, TAU / self.period, self.phase,
                              e1, e2, tt), scalar)


@dataclass(frozen=True)
class Helix(_Endless):
    """A circle that advances ``pitch_m`` along the normal per turn (per ``period``).

    Unbounded (``duration`` None): choose the sampled duration so that it
    stays in the workspace; ``pitch_m`` < 0 descends along the normal.
    """

    center: tuple
    radius: float
    period: float
    pitch_m: float
    phase: float = 0.0
    normal: tuple = (0.0, 0.0, 1.0)
    basis: tuple = field(init=False, repr=False, compare=False, default=None)  # (e1, e2, n), derived

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive("radius", self.radius))
        object.__setattr__(self, "pitch_m", _number("pitch_m", self.pitch_m))
        _periodic_in_plane(self)

    def evaluate(self, t):
        tt, scalar = times(t)
        e1, e2, n = self.basis
        r = self.radius
        P, dP, ddP = _ellipse(np.array(self.center), r, r, TAU / self.period, self.phase, e1, e2, tt)
        rise = self.pitch_m / self.period
        P = P + np.outer(rise * tt, n)
        dP = dP + rise * n
        return _out(P, dP, ddP, scalar)


@dataclass(frozen=True)
class Harmonic(_Endless):
    """A sum of sinusoids per axis: P_k(t) = offset_k + Σ (c cos ωt + s sin ωt) over the k-axis terms.

    ``terms`` is a tuple of (axis 0|1|2, ω in rad/s, c, s).  Covers the
    reference paths of theory §4 exactly as printed.  ``period`` is the common
    period (informative; used for default durations).
    """

    offset: tuple
    terms: tuple
    period: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "offset", _tup3("offset", self.offset))
        clean = []
        for i, term in enumerate(self.terms):
            try:
                axis, w, c, s = term
            except (TypeError, ValueError):
                raise InputError(f"terms[{i}]", f"must be (axis, omega, cos_amp, sin_amp), got {term!r}") from None
            if axis not in (0, 1, 2) or isinstance(axis, bool):
                raise InputError(f"terms[{i}]", f"axis must be 0, 1 or 2, got {axis!r}")
            clean.append((int(axis), _number(f"terms[{i}].omega", w), _number(f"terms[{i}].cos", c),
                          _number(f"terms[{i}].sin", s)))
        object.__setattr__(self, "terms", tuple(clean))
        if self.period is not None:
            object.__setattr__(self, "period", _positive("period", self.period))

    def time_scaled(self, factor: float) -> "Harmonic":
        """The same path run ``factor`` times faster: P(t) -> P(factor·t) (ω -> factor·ω)."""
        k = _positive("factor", factor)
        return Harmonic(self.offset, tuple((a, w * k, c, s) for a, w, c, s in self.terms),
                        None if self.period is None else self.period / k)

    def evaluate(self, t):
        tt, scalar = times(t)
        N = tt.shape[0]
        P = np.tile(np.array(self.offset), (N, 1))
        dP = np.zeros((N, 3))
        ddP = np.zeros((N, 3))
        for axis, w, c, s in self.terms:
            cw, sw = np.cos(w * tt), np.sin(w * tt)
            P[:, axis] += c * cw + s * sw
            dP[:, axis] += w * (s * cw - c * sw)
            ddP[:, axis] -= (w * w) * (c * cw + s * sw)
        return _out(P, dP, ddP, scalar)


@dataclass(frozen=True)
class Line:
    """Straight line p0 → p1 in ``duration`` s, quintic time scaling (at rest at both ends)."""

    p0: tuple
    p1: tuple
    duration: float

    def __post_init__(self):
        object.__setattr__(self, "p0", _tup3("p0", self.p0))
        object.__setattr__(self, "p1", _tup3("p1", self.p1))
        object.__setattr__(self, "duration", _positive("duration", self.duration))

    def evaluate(self, t):
        tt, scalar = times(t)
        s, ds, dds = QuinticScaling(self.duration).evaluate(tt)
        p0 = np.array(self.p0)
        d = np.array(self.p1) - p0
        return _out(p0 + np.outer(s, d), np.outer(ds, d), np.outer(dds, d), scalar)


@dataclass(frozen=True)
class PointToPoint:
    """Straight move p0 → p1 in the shortest time of a smooth profile within |v| ≤ v_max, |a| ≤ a_max.

    ``profile`` 'auto' | 'quintic' | 'trapezoid' (see ``timing``): the
    default takes whichever of a quintic and a trapezoid with smoothstep
    ramps is faster.  Zero velocity and acceleration at both ends.
    """

    p0: tuple
    p1: tuple
    v_max: float
    a_max: float
    profile: str = "auto"
    move: LimitedMove = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        p0, p1 = _vec3("p0", self.p0), _vec3("p1", self.p1)
        object.__setattr__(self, "p0", tuple(map(float, p0)))
        object.__setattr__(self, "p1", tuple(map(float, p1)))
        object.__setattr__(self, "move", LimitedMove(float(np.linalg.norm(p1 - p0)),
                                                     self.v_max, self.a_max, self.profile))
        object.__setattr__(self, "v_max", self.move.v_max)
        object.__setattr__(self, "a_max", self.move.a_max)

    @property
    def duration(self) -> float:
        return self.move.duration

    def evaluate(self, t):
        tt, scalar = times(t)
        p0 = np.array(self.p0)
        d = np.array(self.p1) - p0
        L = self.move.distance_m
        u = d / L if L > 0 else np.zeros(3)
        s, v, a = self.move.evaluate(tt)
        return _out(p0 + np.outer(s, u), np.outer(v, u), np.outer(a, u), scalar)


@dataclass(frozen=True)
class Dwell:
    """Stand still at ``point`` for ``duration`` s."""

    point: tuple
    duration: float

    def __post_init__(self):
        object.__setattr__(self, "point", _tup3("point", self.point))
        object.__setattr__(self, "duration", _nonnegative("duration", self.duration))

    def evaluate(self, t):
        tt, scalar = times(t)
        N = tt.shape[0]
        return _out(np.tile(np.array(self.point), (N, 1)), np.zeros((N, 3)), np.zeros((N, 3)), scalar)


@dataclass(frozen=True)
class Sequence:
    """Segments played one after the other, each on its own clock starting at 0.

    Every segment but the last needs a finite ``duration``.  Consecutive
    segments must join with the same position and velocity (to ``tol_m`` and
    ``tol_m`` per second): a jump in either would need infinite acceleration.
    Acceleration may jump at a joint.  Before 0 the first segment is
    evaluated (it holds its start if finite); after the end, the last.
    """

    segments: tuple
    tol_m: float = 1e-9

    def __post_init__(self):
        object.__setattr__(self, "tol_m", _nonnegative("tol_m", self.tol_m))
        try:
            segs = tuple(self.segments)
        except TypeError:
            raise InputError("segments", f"must be a sequence of paths, got {self.segments!r}") from None
        if not segs:
            raise InputError("segments", "must contain at least one path")
        for i, seg in enumerate(segs):
            if not hasattr(seg, "evaluate"):
                raise InputError(f"segments[{i}]", f"is not a path (no evaluate): {seg!r}")
            if i < len(segs) - 1 and seg.duration is None:
                raise InputError(f"segments[{i}]", "has no finite duration, so nothing can follow it")
        for i in range(len(segs) - 1):
            Pa, dPa, _ = segs[i].evaluate(segs[i].duration)
            Pb, dPb, _ = segs[i + 1].evaluate(0.0)
            if np.max(np.abs(Pa - Pb)) > self.tol_m:
                raise InputError(f"segments[{i + 1}]",
                                 f"starts at {tuple(Pb.tolist())} but segment {i} ends at {tuple(Pa.tolist())}")
            if np.max(np.abs(dPa - dPb)) > self.tol_m:
                raise InputError(f"segments[{i + 1}]", f"starts with velocity {tuple(dPb.tolist())} but segment {i} "
                                 f"ends with {tuple(dPa.tolist())}")
        object.__setattr__(self, "segments", segs)

    @property
    def starts(self) -> np.ndarray:
        """Start time of every segment on the sequence's clock."""
        d = [s.duration for s in self.segments[:-1]]
        return np.concatenate(([0.0], np.cumsum(d)))

    @property
    def duration(self):
        last = self.segments[-1].duration
        return None if last is None else float(self.starts[-1] + last)

    def evaluate(self, t):
        tt, scalar = times(t)
        starts = self.starts
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(self.segments) - 1)
        P, dP, ddP = np.empty((tt.size, 3)), np.empty((tt.size, 3)), np.empty((tt.size, 3))
        for i in np.unique(idx):
            m = idx == i
            P[m], dP[m], ddP[m] = self.segments[i].evaluate(tt[m] - starts[i])
        return _out(P, dP, ddP, scalar)


def default_duration(path) -> float | None:
    """A path's own duration, else one period (None if it has neither)."""
    if path.duration is not None:
        return float(path.duration)
    return getattr(path, "period", None)
