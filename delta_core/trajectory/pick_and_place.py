"""The standard pick-and-place cycle of Delta robots (the "25-305-25 mm" cycle).

One cycle: from the pick point go up ``height_m`` (+z, towards the base),
across ``width_m`` along the horizontal ``direction``, down ``height_m`` to the
place point, optionally dwell, and back the same way (up, across, down,
dwell).  Each of the six straight moves is a velocity/acceleration-limited
``LimitedMove`` (see ``timing``).  Corners are blended by *overlapping*
consecutive moves: the horizontal move starts when a fraction ``1 - blend`` of
the lift has elapsed, and the descent starts ``blend`` × its duration before
the horizontal move ends.  The platform position is the sum of the shifted
moves, so P, Ṗ and P̈ stay exact and C² continuous; ``blend = 0`` gives sharp
stop-and-go corners, ``blend = 1`` starts the horizontal move together with
the lift.

While two moves overlap their velocities and accelerations add as vectors, so
the blended path would exceed the limits; the whole cycle is therefore slowed
uniformly (every move rebuilt with v_max/k, a_max/k²) by the smallest
k ≥ 1 that brings the peak |Ṗ| and |P̈| of the composite back within
``v_max`` and ``a_max``.  The peaks are found on a dense grid and refined by a
bounded scalar search; ``time_scale`` records k.  The full height is reached
as long as the lift ends before the descent starts (checked).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from ..errors import InputError, KinematicsError
from .paths import _out, _tup3, _vec3, times
from .timing import LimitedMove, _nonnegative, _positive

STANDARD_HEIGHT_M = 0.025
STANDARD_WIDTH_M = 0.305
_UP = np.array([0.0, 0.0, 1.0])
_GRID = 20_000          # samples per cycle used to locate the peaks
_MARGIN = 1.0 + 1e-9    # keeps the refined peaks strictly within the limits


def _moves(h, w, u, v, a, blend, dwell, profile):
    """[(start time, LimitedMove, unit direction)] of one cycle and the cycle time."""
    up = LimitedMove(h, v, a, profile)
    across = LimitedMove(w, v, a, profile)
    Tv, Th = up.duration, across.duration
    if Th + 1e-15 < 2.0 * blend * Tv:
        raise InputError("blend", f"{blend:.6g} is too large for this cycle: the descent would start "
                         f"before the lift ends (horizontal move {Th:.6g} s, vertical {Tv:.6g} s)")
    t_across = (1.0 - blend) * Tv
    t_down = t_across + Th - blend * Tv
    half = t_down + Tv
    t_up2 = half + dwell
    t_back = t_up2 + (1.0 - blend) * Tv
    t_down2 = t_back + Th - blend * Tv
    cycle = t_down2 + Tv + dwell
    moves = ((0.0, up, _UP), (t_across, across, u), (t_down, up, -_UP),
             (t_up2, up, _UP), (t_back, across, -u), (t_down2, up, -_UP))
    return moves, cycle


def _composite(moves, tt):
    N = tt.shape[0]
    P, dP, ddP = np.zeros((N, 3)), np.zeros((N, 3)), np.zeros((N, 3))
    for t0, move, u in moves:
        s, v, a = move.evaluate(tt - t0)
        P += np.outer(s, u)
        dP += np.outer(v, u)
        ddP += np.outer(a, u)
    return P, dP, ddP


def _peak(moves, cycle, which):
    """Max over the cycle of |Ṗ| (which=1) or |P̈| (which=2), grid + bounded refinement."""
    tg = np.linspace(0.0, cycle, _GRID + 1)
    mag = np.linalg.norm(_composite(moves, tg)[which], axis=1)
    best = float(mag.max())
    # refine around the largest few grid maxima (the global one may sit between grid points)
    for i in np.argsort(mag)[-4:]:
        lo, hi = tg[max(i - 1, 0)], tg[min(i + 1, _GRID)]
        res = minimize_scalar(lambda x: -np.linalg.norm(_composite(moves, np.array([x]))[which][0]),
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})
        best = max(best, -float(res.fun))
    return best


@dataclass(frozen=True)
class PickAndPlace:
    """The standard Delta cycle; see the module docstring.

    ``pick``: the start/pick point (m).  ``direction``: horizontal vector from
    pick to place (normalised; must have no z component).  ``cycles``: number
    of repetitions (``duration`` = cycles × ``cycle_time``; the path holds the
    pick point outside [0, duration]).  ``v_max`` m/s and ``a_max`` m/s² bound
    |Ṗ| and |P̈| of the blended path.
    """

    pick: tuple
    height_m: float = STANDARD_HEIGHT_M
    width_m: float = STANDARD_WIDTH_M
    direction: tuple = (1.0, 0.0, 0.0)
    v_max: float = 1.0
    a_max: float = 10.0
    blend: float = 0.5
    dwell_s: float = 0.0
    cycles: int = 1
    profile: str = "auto"
    time_scale: float = field(init=False, default=1.0)
    cycle_time: float = field(init=False, default=0.0)
    moves: tuple = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self):
        object.__setattr__(self, "pick", _tup3("pick", self.pick))
        h = _positive("height_m", self.height_m)
        w = _positive("width_m", self.width_m)
        d = _vec3("direction", self.direction)
        if abs(d[2]) > 1e-12 * max(1.0, float(np.linalg.norm(d))) or np.linalg.norm(d[:2]) == 0.0:
            raise InputError("direction", f"must be a non-zero horizontal vector (z = 0), got {tuple(d)}")
        u = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d[:2])
        v = _positive("v_max", self.v_max)
        a = _positive("a_max", self.a_max)
        blend = _nonnegative("blend", self.blend)
        if blend > 1.0:
            raise InputError("blend", f"must be in [0, 1], got {self.blend!r}")
        dwell = _nonnegative("dwell_s", self.dwell_s)
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, (int, np.integer)) or self.cycles < 1:
            raise InputError("cycles", f"must be a positive integer, got {self.cycles!r}")
        moves, cycle = _moves(h, w, u, v, a, blend, dwell, self.profile)
        k = 1.0
        if blend > 0.0:  # without overlap every move already respects the limits
            k = max(1.0, _peak(moves, cycle, 1) / v, math.sqrt(_peak(moves, cycle, 2) / a)) * _MARGIN
            moves, cycle = _moves(h, w, u, v / k, a / (k * k), blend, dwell, self.profile)
        for name, val in (("height_m", h), ("width_m", w), ("direction", tuple(map(float, u))), ("v_max", v),
                          ("a_max", a), ("blend", blend), ("dwell_s", dwell), ("cycles", int(self.cycles)),
                          ("time_scale", k), ("cycle_time", cycle), ("moves", moves)):
            object.__setattr__(self, name, val)

    @property
    def duration(self) -> float:
        return self.cycles * self.cycle_time

    @property
    def place(self) -> tuple:
        return tuple(np.array(self.pick) + self.width_m * np.array(self.direction))

    @property
    def scale(self) -> float:
        """Size relative to the standard 305 mm cycle."""
        return self.width_m / STANDARD_WIDTH_M

    def evaluate(self, t):
        tt, scalar = times(t)
        T = self.cycle_time
        local = np.where((tt > 0.0) & (tt < self.duration), np.mod(tt, T), 0.0)
        P, dP, ddP = _composite(self.moves, local)
        return _out(np.array(self.pick) + P, dP, ddP, scalar)

    @classmethod
    def for_robot(cls, desc, *, margin: float = 0.9, check_samples: int = 400, **kw) -> "PickAndPlace":
        """The standard cycle centred on ``desc.home`` (pick and place at the home height).

        If the 25 × 305 mm cycle leaves the workspace (``check_pose`` refuses a
        sample: out of reach, joint limit or near a singularity), height and
        width are scaled down together by bisection to the largest reachable
        factor, times ``margin`` to stay clear of the boundary.  Keyword
        arguments (v_max, a_max, blend, dwell_s, cycles, direction, profile)
        are passed on; the limits are kept as given.
        """
        from ..kinematics import check_pose

        if not (0.0 < margin <= 1.0):
            raise InputError("margin", f"must be in (0, 1], got {margin!r}")
        for k in ("pick", "height_m", "width_m"):
            if k in kw:
                raise InputError(k, "is chosen by for_robot; build PickAndPlace directly to set it")
        home = np.asarray(desc.home, dtype=float)
        full = cls(pick=tuple(home), **kw)  # validates the keyword arguments before any search
        u = np.array(full.direction)

        def make(k):
            return cls(pick=tuple(home - 0.5 * k * STANDARD_WIDTH_M * u), height_m=k * STANDARD_HEIGHT_M,
                       width_m=k * STANDARD_WIDTH_M, **kw)

        def reachable(k):
            # The uniform slow-down for the limits changes timing, not geometry, so the
            # candidate's points come from the unscaled moves (no peak search per try).
            moves, cycle = _moves(k * STANDARD_HEIGHT_M, k * STANDARD_WIDTH_M, u, full.v_max, full.a_max,
                                  full.blend, full.dwell_s, full.profile)
            pick = home - 0.5 * k * STANDARD_WIDTH_M * u
            P = pick + _composite(moves, np.linspace(0.0, cycle, check_samples))[0]
            try:
                check_pose(desc, P)
            except KinematicsError:
                return False
            return True

        if reachable(1.0):
            return make(1.0)
        lo, hi = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if reachable(mid) else (lo, mid)
        k = margin * lo
        for _ in range(60):  # reachability need not be monotone in k: back off until it holds
            if k > 0 and reachable(k):
                return make(k)
            k *= margin if margin < 1.0 else 0.9
        raise KinematicsError("no pick-and-place cycle around the home pose is reachable", point=home)
