"""Sampled platform trajectories: the ``Trajectory`` record and ``sample``."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .paths import default_duration

# The most samples one request may ask for: 10 columns of 8-byte floats make
# 400 MB, about 1.4 h at 1 kHz.  Longer runs are split into windows.
MAX_SAMPLES = 5_000_000


def _first_bad(mask) -> int:
    return int(np.argwhere(mask)[0, 0])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Platform positions P (N, 3) m, velocities dP m/s and accelerations ddP m/s² at times t (N,) s.

    Validated on construction: shapes, finite values (the error names the
    array and the sample) and strictly increasing t.  The arrays are copied
    and made read-only.
    """

    t: np.ndarray
    P: np.ndarray
    dP: np.ndarray
    ddP: np.ndarray

    def __post_init__(self):
        try:
            t = np.array(self.t, dtype=float)
        except (TypeError, ValueError):
            raise InputError("trajectory.t", "must be a 1-D array of numbers") from None
        if t.ndim != 1 or t.size == 0:
            raise InputError("trajectory.t", f"must be a non-empty 1-D array, got shape {t.shape}")
        N = t.size
        bad = ~np.isfinite(t)
        if bad.any():
            raise InputError("trajectory.t", "contains a non-finite time", _first_bad(bad))
        if N > 1:
            step = np.diff(t) <= 0.0
            if step.any():
                k = _first_bad(step) + 1
                raise InputError("trajectory.t", f"must increase strictly: t = {float(t[k])!r} follows "
                                 f"t = {float(t[k - 1])!r}", k)
        t.setflags(write=False)
        object.__setattr__(self, "t", t)
        for name in ("P", "dP", "ddP"):
            try:
                a = np.array(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"trajectory.{name}", "must be an (N, 3) array of numbers") from None
            if a.shape != (N, 3):
                raise InputError(f"trajectory.{name}", f"must have shape ({N}, 3) to match t, got {a.shape}")
            bad = ~np.isfinite(a)
            if bad.any():
                raise InputError(f"trajectory.{name}", "contains a non-finite value", _first_bad(bad))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return self.t.size

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def slice(self, t0: float, t1: float) -> "Trajectory":
        """The samples with t0 <= t <= t1 (both ends included)."""
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
            raise InputError("slice", f"needs finite t0 <= t1, got ({t0!r}, {t1!r})")
        m = (self.t >= t0) & (self.t <= t1)
        if not m.any():
            raise InputError("slice", f"no sample lies in [{t0!r}, {t1!r}] "
                             f"(trajectory spans [{float(self.t[0])!r}, {float(self.t[-1])!r}])")
        return Trajectory(self.t[m], self.P[m], self.dP[m], self.ddP[m])


def sample(path, duration: float | None = None, rate_hz: float = 1000.0, t0: float = 0.0) -> Trajectory:
    """Sample a path at t_k = t0 + k / rate_hz, k = 0 … N−1, N = round(duration · rate_hz) + 1.

    Both ends are included: the last sample is at t0 + duration whenever
    duration · rate_hz is an integer (otherwise at the nearest grid time).
    t_k is computed as k / rate_hz, not by accumulation, so it carries no
    drift.  ``duration`` defaults to one period of a periodic path, or to a
    finite path's own duration rounded UP to the grid (N = ⌈duration ·
    rate_hz⌉ + 1), so that its final rest point is always sampled.
    """
    round_up = False
    if duration is None:
        duration = default_duration(path)
        if duration is None:
            raise InputError("duration", "is required: the path has neither a duration nor a period")
        round_up = path.duration is not None
    for name, v in (("duration", duration), ("rate_hz", rate_hz), ("t0", t0)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
            raise InputError(name, f"must be a finite number, got {v!r}")
    if duration < 0:
        raise InputError("duration", f"must be >= 0, got {duration!r}")
    if rate_hz <= 0:
        raise InputError("rate_hz", f"must be > 0, got {rate_hz!r}")
    steps = duration * rate_hz
    if not steps < MAX_SAMPLES:       # also inf (1e300 × 1e300): refused before any rounding
        raise InputError("duration", f"× rate gives {steps:.6g} samples, more than the limit of {MAX_SAMPLES}")
    # the 1e-9 keeps an exact grid multiple, formed with rounding error, from gaining a sample
    n = (math.ceil(steps - 1e-9) if round_up else int(round(steps))) + 1
    if n > MAX_SAMPLES:
        raise InputError("duration", f"× rate gives {n} samples, more than the limit of {MAX_SAMPLES}")
    t = t0 + np.arange(n) / float(rate_hz)
    P, dP, ddP = path.evaluate(t)
    return Trajectory(t, P, dP, ddP)
