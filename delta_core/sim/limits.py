"""Where a simulated run left the active joints' range (``RobotDescription.joint_limits``).

The plant integrates the equations of motion and knows no end stops: a
badly tuned controller can swing an arm past its range or drive a slider
off its rail, and the run goes on as if the joint were free.  The desired
path is always inside the range (its IK refuses samples outside), so any
excursion comes from the controller's transient.  This module reports
them, per robot and leg, from a run's recorded joints; the CLI prints them
with the summary, so a user never reads tracking figures of a run the real
robot could not make.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Excursion:
    """One leg outside its range during a run (times in s, values in rad or m)."""

    case: int          # robot of a lock-step run (0 for a single robot)
    leg: int           # 1, 2, 3
    side: str          # "low" or "high"
    limit: float       # the bound that was crossed
    t_first: float     # first recorded tick outside
    t_last: float      # last recorded tick outside
    extreme: float     # farthest value past the bound
    ticks: int         # recorded ticks outside

    def describe(self, unit: str) -> str:
        sign = "<" if self.side == "low" else ">"
        robot = f"robot {self.case}, " if self.case else ""
        return (f"{robot}leg {self.leg} outside its range from t = {self.t_first:.4g} s to {self.t_last:.4g} s "
                f"({self.ticks} ticks): q = {self.extreme:.6g} {unit} {sign} {self.limit:.6g} {unit}")

    def as_dict(self) -> dict:
        return asdict(self)


def joint_limit_excursions(desc, t, q) -> tuple:
    """The excursions of joints ``q`` (T, 3) or (T, K, 3) at times ``t`` (T,) past ``desc.joint_limits``.

    Empty when every recorded tick is inside [low, high].  Recorded ticks
    only: a swing shorter than one control period between two ticks is
    not seen.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim == 2:
        q = q[:, None, :]
    if q.ndim != 3 or q.shape[0] != t.shape[0] or q.shape[2] != 3:
        raise InputError("q", f"must be (T, 3) or (T, K, 3) with T = len(t) = {t.shape[0]}, got {q.shape}")
    lo, hi = desc.joint_limits
    out = []
    for k in range(q.shape[1]):
        for leg in range(3):
            out += _one(t, q[:, k, leg], k, leg + 1, lo, hi)
    return tuple(out)


def _one(t, qi, case, leg, lo, hi) -> list:
    found = []
    for side, limit, outside, extreme in (("low", lo, qi < lo, np.min), ("high", hi, qi > hi, np.max)):
        idx = np.flatnonzero(outside)
        if idx.size:
            found.append(Excursion(case, leg, side, float(limit), float(t[idx[0]]), float(t[idx[-1]]),
                                   float(extreme(qi[idx])), int(idx.size)))
    return found


def _leg_then_low(item) -> tuple:
    (leg, side), _ = item
    return leg, side != "low"            # the order joint_limit_excursions gives


class ExcursionTracker:
    """The same report for a loop that sees one tick at a time (the ROS simulator node).

    ``update(t, q)`` costs six float comparisons while the joints are inside;
    ``excursions()`` gives what ``joint_limit_excursions`` gives for the ticks seen.
    """

    def __init__(self, desc, case: int = 0):
        self.lo, self.hi = (float(v) for v in desc.joint_limits)
        self.case = case
        self._seen = {}                 # (leg, side) -> [t_first, t_last, extreme, ticks]

    def update(self, t: float, q) -> tuple:
        """Record the tick ``t`` with active joints ``q`` (3,); the (leg, side) pairs it crossed first."""
        lo, hi = self.lo, self.hi
        q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
        if lo <= q1 <= hi and lo <= q2 <= hi and lo <= q3 <= hi:
            return ()
        new = []
        for leg, v in enumerate((q1, q2, q3), start=1):
            side = "low" if v < lo else ("high" if v > hi else None)
            if side is None:
                continue
            rec = self._seen.get((leg, side))
            if rec is None:
                self._seen[(leg, side)] = [t, t, v, 1]
                new.append((leg, side))
            else:
                rec[1], rec[3] = t, rec[3] + 1
                rec[2] = min(rec[2], v) if side == "low" else max(rec[2], v)
        return tuple(new)

    def excursions(self) -> tuple:
        out = []
        for (leg, side), (t0, t1, ext, n) in sorted(self._seen.items(), key=_leg_then_low):
            out.append(Excursion(self.case, leg, side, self.lo if side == "low" else self.hi,
                                 float(t0), float(t1), float(ext), int(n)))
        return tuple(out)
