"""Interpolation between trajectory points as ros2_control's
joint_trajectory_controller does it (``interpolation_method: splines``):
quintic segments when points carry positions, velocities and accelerations,
cubic with positions and velocities, linear with positions only.  Before the
first point the segment starts from the state given as ``start`` (the
controller's state when the trajectory began); at the last point its own
values are returned, after it the last position is held at rest.  No ROS imports: plain numpy.
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np


def _segment_coefficients(T, q0, v0, a0, q1, v1, a1):
    """Coefficients c[k] (k = 0..5) of q(τ) = Σ c_k τ^k on [0, T], per joint."""
    T = T[:, None]
    z = np.zeros_like(q0)
    if v0 is None:                      # linear
        return np.stack((q0, (q1 - q0) / T, z, z, z, z), axis=1)
    if a0 is None:                      # cubic
        c2 = (3.0 * (q1 - q0) - (2.0 * v0 + v1) * T) / T ** 2
        c3 = (2.0 * (q0 - q1) + (v0 + v1) * T) / T ** 3
        return np.stack((q0, v0, c2, c3, z, z), axis=1)
    c3 = (20.0 * (q1 - q0) - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T ** 2) / (2.0 * T ** 3)
    c4 = (30.0 * (q0 - q1) + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T ** 2) / (2.0 * T ** 4)
    c5 = (12.0 * (q1 - q0) - 6.0 * (v1 + v0) * T - (a0 - a1) * T ** 2) / (2.0 * T ** 5)
    return np.stack((q0, v0, 0.5 * a0, c3, c4, c5), axis=1)


class PiecewiseSpline:
    """Spline through knots ``t_ns`` (int nanoseconds, strictly increasing).

    ``x`` (N, n) positions, ``dx``/``ddx`` rates or None.  ``start`` =
    (x0, dx0, ddx0) is the state at t = 0 used when the first knot is later
    than 0.  ``evaluate(t_ns)`` returns (x, dx, ddx) as (n,) arrays.
    """

    def __init__(self, t_ns, x, dx=None, ddx=None, start=None):
        t_ns = np.asarray(t_ns, dtype=np.int64)
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if t_ns.ndim != 1 or t_ns.size == 0 or x.shape[0] != t_ns.size:
            raise ValueError(f"need N >= 1 knots with N positions, got {t_ns.shape} and {x.shape}")
        if np.any(np.diff(t_ns) <= 0):
            raise ValueError("knot times must increase strictly")
        n = x.shape[1]
        dx = None if dx is None else np.asarray(dx, float).reshape(-1, n)
        ddx = None if ddx is None else np.asarray(ddx, float).reshape(-1, n)
        if dx is None:
            ddx = None
        if start is not None and t_ns[0] > 0:
            x0, v0, a0 = (np.asarray(s, float).reshape(n) if s is not None else np.zeros(n) for s in start)
            t_ns = np.concatenate(([0], t_ns))
            x = np.vstack((x0, x))
            dx = None if dx is None else np.vstack((v0, dx))
            ddx = None if ddx is None else np.vstack((a0, ddx))
        self.t_ns = t_ns
        self.x, self.dx, self.ddx = x, dx, ddx
        self.order = 1 if dx is None else (3 if ddx is None else 5)
        if t_ns.size > 1:
            T = np.diff(t_ns) * 1e-9
            sl0, sl1 = slice(0, -1), slice(1, None)
            self._c = _segment_coefficients(
                T, x[sl0], None if dx is None else dx[sl0], None if ddx is None else ddx[sl0],
                x[sl1], None if dx is None else dx[sl1], None if ddx is None else ddx[sl1])
        else:
            self._c = np.zeros((0, 6, n))
        self._zero = np.zeros(n)
        # the knots and coefficients as Python lists, made here (where a trajectory is received,
        # not in the first control cycle that follows it: ~5 ms for 3000 segments)
        self._knots, self._coef = self.t_ns.tolist(), self._c.tolist()

    @property
    def end_ns(self) -> int:
        return int(self.t_ns[-1])

    def evaluate(self, t_ns: int):
        """(x, dx, ddx) at ``t_ns`` (relative to the trajectory start)."""
        t = self.t_ns
        if t_ns >= t[-1]:
            if t_ns == t[-1]:          # the last point itself, with its own rates
                return (self.x[-1].copy(), self._zero.copy() if self.dx is None else self.dx[-1].copy(),
                        self._zero.copy() if self.ddx is None else self.ddx[-1].copy())
            return self.x[-1].copy(), self._zero.copy(), self._zero.copy()
        if t_ns < t[0]:       # before the first knot and no start state: hold it
            return self.x[0].copy(), self._zero.copy(), self._zero.copy()
        # on Python floats: a controller evaluates once per cycle, and numpy's per-call cost on
        # (n,) arrays was most of an evaluation
        i = bisect_right(self._knots, int(t_ns)) - 1
        # τ from integer nanoseconds: exactly 0 at a knot, where the
        # polynomial returns the knot's own values (c0, c1, 2·c2) exactly.
        tau = (int(t_ns) - self._knots[i]) * 1e-9
        x, dx, ddx = [], [], []
        # per joint, the same operations in the same order as numpy's elementwise form would do
        for c0, c1, c2, c3, c4, c5 in zip(*self._coef[i]):
            x.append(c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))))
            dx.append(c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5))))
            ddx.append(2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5)))
        return np.array(x), np.array(dx), np.array(ddx)
