"""Joint trajectories as the host sends them: samples and their interpolant.

A ``JointTrajectory`` holds sample times t (N,), joint values q (N, 3) and,
when known, rates dq and ddq.  Between samples the joint path is the Hermite
polynomial that matches every given derivative: quintic when ddq is given,
cubic when only dq is, and the C² cubic spline (not-a-knot) of q alone
otherwise.  That interpolant *is* the ideal trajectory whose step times the
board must reproduce (never late, at most ``max_early_s`` early).
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import TrajectoryInputError

DEGREE = 5  # every piece is stored as a quintic in the local s in [0, 1]
#: longest trajectory the host plans in one piece: the checks run on a <= 1 ms grid, so this
#: bounds the work and memory of a request (3.6e6 grid points); split longer motions
MAX_DURATION_S = 3600.0
MAX_SAMPLES = 2_000_000


def _arr(name, v, shape_tail):
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryInputError(f"{name}: must be numeric") from None
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        raise TrajectoryInputError(f"{name}: expected shape (N{''.join(f', {s}' for s in shape_tail)}),"
                                   f" got {a.shape}")
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        raise TrajectoryInputError(f"{name}: non-finite value at sample {int(bad[0, 0])}")
    return a


@dataclass(frozen=True)
class JointTrajectory:
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray | None = None
    ddq: np.ndarray | None = None

    def __post_init__(self):
        t = _arr("t", self.t, ())
        q = _arr("q", self.q, (3,))
        if t.size < 2:
            raise TrajectoryInputError(f"need at least 2 samples, got {t.size}")
        if t.size > MAX_SAMPLES:
            raise TrajectoryInputError(f"{t.size} samples: at most {MAX_SAMPLES} in one trajectory (split it)")
        if q.shape[0] != t.size:
            raise TrajectoryInputError(f"q has {q.shape[0]} samples but t has {t.size}")
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            raise TrajectoryInputError(f"t must increase strictly: sample {int(bad[0]) + 1} "
                                       f"(t={t[bad[0] + 1]!r}) does not follow t={t[bad[0]]!r}")
        if t[-1] - t[0] > MAX_DURATION_S:
            raise TrajectoryInputError(f"the trajectory lasts {t[-1] - t[0]:.6g} s: at most {MAX_DURATION_S:g} s "
                                       f"in one piece (split it)")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        for name in ("dq", "ddq"):
            v = getattr(self, name)
            if v is not None:
                a = _arr(name, v, (3,))
                if a.shape != q.shape:
                    raise TrajectoryInputError(f"{name} has shape {a.shape}, q has {q.shape}")
                object.__setattr__(self, name, a)
        if self.ddq is not None and self.dq is None:
            raise TrajectoryInputError("ddq given without dq")

    # ------------------------------------------------------------ views
    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def scaled(self, k: float) -> "JointTrajectory":
        """The same path k times slower (t -> t0 + k (t - t0)): rates / k, accelerations / k²."""
        t = self.t[0] + k * (self.t - self.t[0])
        return JointTrajectory(t, self.q, None if self.dq is None else self.dq / k,
                               None if self.ddq is None else self.ddq / (k * k))

    def shifted(self, dt: float) -> "JointTrajectory":
        return JointTrajectory(self.t + dt, self.q, self.dq, self.ddq)

    # ------------------------------------------------------------ interpolant
    def coefficients(self) -> np.ndarray:
        """Power-basis coefficients c[i, axis, j] of piece i in s = (t - t_i)/h_i, j = 0..5."""
        h = np.diff(self.t)[:, None]
        p0, p1 = self.q[:-1], self.q[1:]
        dq = self.dq
        if dq is None:
            from scipy.interpolate import CubicSpline
            bc = "not-a-knot" if self.t.size > 3 else "natural"
            dq = CubicSpline(self.t, self.q, axis=0, bc_type=bc)(self.t, 1)
        v0, v1 = dq[:-1] * h, dq[1:] * h
        c = np.zeros(p0.shape + (DEGREE + 1,))
        dp = p1 - p0
        c[..., 0], c[..., 1] = p0, v0
        if self.ddq is None:
            c[..., 2] = 3 * dp - 2 * v0 - v1
            c[..., 3] = -2 * dp + v0 + v1
        else:
            a0, a1 = self.ddq[:-1] * h * h, self.ddq[1:] * h * h
            c[..., 2] = a0 / 2
            c[..., 3] = 10 * dp - 6 * v0 - 4 * v1 - (3 * a0 - a1) / 2
            c[..., 4] = -15 * dp + 8 * v0 + 7 * v1 + (3 * a0 - 2 * a1) / 2
            c[..., 5] = 6 * dp - 3 * (v0 + v1) - (a0 - a1) / 2
        return c

    def evaluate(self, times, coeffs=None):
        """(q, dq, ddq) of the interpolant at ``times`` (M,) -> three (M, 3) arrays."""
        tt = np.asarray(times, dtype=float)
        c = self.coefficients() if coeffs is None else coeffs
        i = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, self.t.size - 2)
        h = (self.t[i + 1] - self.t[i])[:, None]
        s = ((tt - self.t[i])[:, None]) / h
        ci = c[i]
        q = dq = ddq = 0.0
        for j in range(DEGREE, -1, -1):
            q = q * s + ci[..., j]
        for j in range(DEGREE, 0, -1):
            dq = dq * s + j * ci[..., j]
        for j in range(DEGREE, 1, -1):
            ddq = ddq * s + j * (j - 1) * ci[..., j]
        return q, dq / h, ddq / (h * h)

    def dense(self, max_dt: float = 1e-3, min_points: int = 200, coeffs=None):
        """(t, q, dq, ddq) of the interpolant on a grid fine enough for limit checks.

        ``coeffs``: this trajectory's ``coefficients()`` when the caller has them already.
        """
        n = max(min_points, int(math.ceil(self.duration / max_dt)) + 1)
        tt = np.unique(np.concatenate((np.linspace(self.t[0], self.t[-1], n), self.t)))
        return (tt, *self.evaluate(tt, coeffs))

    # ------------------------------------------------------------ constructors
    @classmethod
    def min_jerk(cls, q0, q1, duration_s: float, t0: float = 0.0) -> "JointTrajectory":
        """Rest-to-rest quintic from q0 to q1 in ``duration_s`` (zero rate and acceleration at both ends)."""
        if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
            raise TrajectoryInputError(f"move time must be a positive number of seconds, got {duration_s!r}")
        q = np.array([q0, q1], dtype=float)
        z = np.zeros_like(q)
        return cls(np.array([t0, t0 + duration_s]), q, z, z)

    @classmethod
    def from_csv(cls, path) -> "JointTrajectory":
        """Columns t, q1..q3 (required), dq1..dq3 and ddq1..ddq3 (used when present).

        The core's inverse-dynamics CSV (t,x,y,z,q1..,dq1..,ddq1..,tau1..) works as is.
        """
        from delta_core.errors import InputError
        from delta_core.loading import read_text
        from delta_core.trajectory.csvio import MAX_FILE_BYTES

        p = Path(path)
        try:    # regular files only (a FIFO would block), bounded, strict UTF-8
            text = read_text(p, MAX_FILE_BYTES)
        except InputError as exc:
            raise TrajectoryInputError(f"trajectory file '{p}' {exc.reason}") from None
        try:
            rows = list(csv.reader(io.StringIO(text)))
        except csv.Error as exc:
            raise TrajectoryInputError(f"{p}: is not valid CSV ({exc})") from None
        rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
        if not rows:
            raise TrajectoryInputError(f"{p}: empty file")
        header = [h.strip().lower() for h in rows[0]]
        need = ["t", "q1", "q2", "q3"]
        missing = [c for c in need if c not in header]
        if missing:
            shown = [h if len(h) <= 16 and h.isidentifier() else "?" for h in header[:12]]  # never file content
            raise TrajectoryInputError(f"{p}: missing column(s) {missing} (have {shown})")
        data = []
        for k, r in enumerate(rows[1:], start=2):
            if len(r) != len(header):
                raise TrajectoryInputError(f"{p}: line {k} has {len(r)} fields, header has {len(header)}")
            try:
                data.append([float(x) for x in r])
            except ValueError:
                raise TrajectoryInputError(f"{p}: line {k} has a non-numeric field") from None
        a = np.array(data, dtype=float).reshape(-1, len(header))
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            raise TrajectoryInputError(f"{p}: non-finite value at line {int(bad[0, 0]) + 2}, "
                                       f"column '{header[int(bad[0, 1])]}'")
        col = {h: a[:, i] for i, h in enumerate(header)}

        def block(prefix):
            names = [f"{prefix}{i}" for i in (1, 2, 3)]
            return np.stack([col[n] for n in names], 1) if all(n in col for n in names) else None

        dq = block("dq")
        ddq = block("ddq") if dq is not None else None
        try:
            return cls(col["t"], block("q"), dq, ddq)
        except TrajectoryInputError as exc:
            raise TrajectoryInputError(f"{p}: {exc}") from None
