"""Plan a joint trajectory into board segments, refusing what the axes cannot do.

``plan(traj, config, ...)`` checks, in this order, and raises a typed
refusal naming the first offending sample, its time, the joint and the
margin — before anything is sent:

1. the start: round(x(t0)) must equal the board's current step position;
2. joint limits (robot description) and step limits (axis config), on the
   exact extremes of the interpolant;
3. step rate and acceleration in steps/s, steps/s² (dense grid, ≤ 1 ms),
   the step rate summed over the axes against the board's ``max_rate_total``,
   and, when ``max_start_rate_hz`` is set, the velocity jumps from and to
   rest at both ends;
4. torque / force by the core's inverse dynamics, model 1 (when a robot
   description is given);
5. the exact ideal step spacing against the pulse limit.

With ``time_scale=True`` failures of 3–5 are fixed by slowing the whole
trajectory down uniformly by the smallest factor that fits (a
``TimeScaledWarning`` says by how much); joint limits are never "fixed".
"""
from __future__ import annotations

import math
import queue
import threading
import warnings
from dataclasses import dataclass

import numpy as np

from . import protocol
from .axis import BoardConfig
from .errors import (AccelerationError, JointLimitError, StartMismatchError, StepRateError,
                     TorqueLimitError)
from .feasibility import check_torques
from .joint_trajectory import JointTrajectory
from .stepping import IdealSteps, SpacingError, compress_times, ideal_steps
from .stepping_kernels import HAVE_NUMBA, min_gap


class TimeScaledWarning(UserWarning):
    """The trajectory was slowed down to fit the limits (time_scale=True)."""


@dataclass(frozen=True)
class Plan:
    """Segments for the three axes, with the exact step ticks they produce.

    Ticks are relative to the tick of trajectory time t0 (the first sample);
    the move starts ``start_anchor`` (= -ceil(early bound)) ticks before it.
    """

    trajectory: JointTrajectory
    time_scale: float
    clock_hz: int
    max_early_s: float
    ideal: tuple
    axes: tuple
    start_positions: tuple
    end_positions: tuple

    @property
    def start_anchor(self) -> int:
        return self.axes[0].start_anchor

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration

    @property
    def steps_commanded(self) -> tuple:
        """Pulses per axis (both directions counted)."""
        return tuple(int(a.counts.sum()) for a in self.axes)

    @property
    def net_steps(self) -> tuple:
        return tuple(int(e - s) for s, e in zip(self.start_positions, self.end_positions))

    @property
    def n_segments(self) -> tuple:
        return tuple(a.n_segments for a in self.axes)

    def step_time_errors_s(self, axis: int) -> np.ndarray:
        """Executed minus ideal step time (s) of every step of an axis (<= 0: early)."""
        a = self.axes[axis]
        return (a.exec_ticks - a.ideal_ticks) / self.clock_hz

    @property
    def max_early_us(self) -> float:
        e = [self.step_time_errors_s(i) for i in range(3) if self.axes[i].exec_ticks.size]
        return float(-np.min(np.concatenate(e)) * 1e6) if e else 0.0

    @property
    def max_late_us(self) -> float:
        e = [self.step_time_errors_s(i) for i in range(3) if self.axes[i].exec_ticks.size]
        return float(np.max(np.concatenate(e)) * 1e6) if e else 0.0

    @property
    def rms_error_us(self) -> float:
        e = [self.step_time_errors_s(i) for i in range(3) if self.axes[i].exec_ticks.size]
        return float(np.sqrt(np.mean(np.concatenate(e) ** 2)) * 1e6) if e else 0.0

    @property
    def peak_step_rate_hz(self) -> tuple:
        """Peak executed step rate per axis: 1 / the shortest spacing between two steps."""
        out = []
        for a in self.axes:
            d = np.diff(a.exec_ticks)
            out.append(float(self.clock_hz / d.min()) if d.size and d.min() > 0 else 0.0)
        return tuple(out)

    def stream_items(self) -> list:
        """(anchor tick, axis, segment item) for every segment, in the order the board needs them."""
        rows = []
        for ax, a in enumerate(self.axes):
            rows += [(int(t), ax, it) for t, it in zip(a.anchors.tolist(), a.items())]
        rows.sort(key=lambda r: (r[0], r[1]))
        return rows

    def payload_bytes(self) -> int:
        """Bytes of every queue_steps item (no framing)."""
        n = 0
        for a in self.axes:
            if a.n_segments:
                n += len(protocol.encode("queue_steps", items=a.items())[1])
        return n


def _nearest_sample(traj, t):
    return int(np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, traj.t.size - 1))


def _limits(traj, config, ideal, desc):
    unit = config.unit
    for j, (ax, ist) in enumerate(zip(config.axes, ideal)):
        spu = ax.steps_per_unit
        lo_q, hi_q = (desc.joint_limits if desc is not None else (-math.inf, math.inf))
        lo = max(lo_q, ax.min_steps / spu)
        hi = min(hi_q, ax.max_steps / spu)
        for x, t in ((ist.x_min, ist.t_min), (ist.x_max, ist.t_max)):
            q = x / spu
            if q < lo - 1e-12 or q > hi + 1e-12:
                lim = lo if q < lo else hi
                raise JointLimitError("joint outside its limits", sample=_nearest_sample(traj, t), t=t,
                                      joint=j, value=q, limit=lim, unit=unit)


def _total_rate(traj, t, rate, max_total):
    """Needed time scale for the step rate summed over the axes (the board's max_rate_total)."""
    if max_total is None:
        return 1.0, None
    total = rate.sum(axis=1)
    k = float(np.max(total)) / float(max_total)
    if k <= 1:
        return 1.0, None
    n = int(np.argmax(total > max_total))
    j = int(np.argmax(rate[n]))
    per = ", ".join(f"{r:.6g}" for r in rate[n])
    return k, StepRateError(f"summed step rate of the three axes ({per} steps/s) above the board's "
                            f"max_rate_total", sample=_nearest_sample(traj, t[n]), t=float(t[n]), joint=j,
                            value=float(total[n]), limit=float(max_total), unit="steps/s", scale=k)


def _rates(traj, config, grid, max_total=None):
    """Needed time scale for step rate and acceleration; raises when not scaling."""
    t, q, dq, ddq = grid
    spu = config.steps_per_unit
    rate = np.abs(dq) * spu
    acc = np.abs(ddq) * spu
    rmax = np.array([a.max_step_rate_hz for a in config.axes])
    amax = np.array([a.max_accel_steps_s2 for a in config.axes])
    k_rate = float(np.max(rate / rmax))
    jump = np.abs(np.stack((dq[0], dq[-1]))) * spu           # the board rests before and after
    smax = np.array([a.max_start_rate_hz or np.inf for a in config.axes])
    k_jump = float(np.max(jump / smax))
    k_acc = math.sqrt(float(np.max(acc / amax)))
    errs = []
    if k_rate > 1:
        n, j = map(int, np.argwhere(rate > rmax)[0])
        errs.append(StepRateError("step rate above the axis limit", sample=_nearest_sample(traj, t[n]),
                                  t=float(t[n]), joint=j, value=float(rate[n, j]), limit=float(rmax[j]),
                                  unit="steps/s", scale=max(k_rate, k_acc)))
    if k_acc > 1:
        n, j = map(int, np.argwhere(acc > amax)[0])
        errs.append(AccelerationError("acceleration above the axis limit", sample=_nearest_sample(traj, t[n]),
                                      t=float(t[n]), joint=j, value=float(acc[n, j]), limit=float(amax[j]),
                                      unit="steps/s²", scale=max(k_rate, k_acc)))
    if k_jump > 1:
        e, j = map(int, np.argwhere(jump > smax)[0])
        n = 0 if e == 0 else t.size - 1
        errs.append(StepRateError(f"velocity jump from rest at the {'start' if e == 0 else 'end'}",
                                  sample=_nearest_sample(traj, t[n]), t=float(t[n]), joint=j,
                                  value=float(jump[e, j]), limit=float(smax[j]), unit="steps/s",
                                  scale=max(k_rate, k_acc, k_jump)))
    k_tot, e_tot = _total_rate(traj, t, rate, max_total)
    if e_tot is not None:
        errs.append(e_tot)
    return max(1.0, k_rate, k_acc, k_jump, k_tot), errs


def _check_dynamic(traj, config, desc, max_total=None, compiled=True, coeffs=None):
    """(needed scale, first error or None) of rate, acceleration and torque (``coeffs``: traj's, if made)."""
    grid = traj.dense(coeffs=coeffs)
    k, errs = _rates(traj, config, grid, max_total)
    if desc is not None:
        t, q, dq, ddq = grid
        unit = config.axes[0].effort_unit
        try:
            _, _, k_tau = check_torques(desc, config.torque_limits, t, q, dq, ddq, unit=unit,
                                        sample_index=lambda n: _nearest_sample(traj, t[n]), compiled=compiled)
        except TorqueLimitError as exc:
            errs.append(exc)
            k_tau = math.inf if exc.scale is None else exc.scale
        k = max(k, k_tau)
    return k, (errs[0] if errs else None)


def plan(traj: JointTrajectory, config: BoardConfig, *, clock_hz: int, start_positions=None,
         robot=None, time_scale: bool = False, min_spacing_ticks: int | None = None,
         max_rate_total: float | None = None, compiled: bool = True) -> Plan:
    """Check and encode ``traj`` for the board (see the module docstring).

    ``max_rate_total``: the board's limit on the step rate summed over the
    axes (identity ``max_rate_total``); the per-axis limit is in ``config``.
    ``compiled``: the compiled kernels (stepping_kernels, the compiled torque
    check) where numba is present; False: the numpy routes, the reference —
    the same plan bit for bit (tests/hardware/test_hw_planner_compiled.py).
    """
    k_total = 1.0
    spu = config.steps_per_unit
    x0 = config.to_steps(traj.q[0])
    want = np.floor(x0 + 0.5).astype(np.int64)
    if start_positions is not None:
        have = np.asarray(start_positions, dtype=np.int64)
        if np.any(have != want):
            j = int(np.flatnonzero(have != want)[0])
            raise StartMismatchError(
                f"trajectory starts at q{j + 1}={traj.q[0, j]:.6g} {config.unit} (step {int(want[j])}) "
                f"but axis {j + 1} is at step {int(have[j])} "
                f"(q={have[j] / spu[j]:.6g} {config.unit}): move there first")
    f = clock_hz
    E = config.max_early_s * f
    min_sp = _min_spacing(config, clock_hz, min_spacing_ticks)
    fast = compiled and HAVE_NUMBA
    for _attempt in range(4):
        coeffs = traj.coefficients()
        if fast:    # the axes on two threads (nogil kernels), the dynamic check beside them
            axes, dyn = _axes_in_two_threads(traj, coeffs, spu, (E, min_sp, f),
                                             lambda: _check_dynamic(traj, config, robot, max_rate_total,
                                                                    coeffs=coeffs))
            ideal = tuple(_result(a[0]) for a in axes)
        else:
            ideal = tuple(ideal_steps(traj.t, coeffs[:, j], spu[j], traj.q[:, j], compiled=False)
                          for j in range(3))
        _limits(traj, config, ideal, robot)
        k, err = _result(dyn) if fast else _check_dynamic(traj, config, robot, max_rate_total, compiled=False,
                                                          coeffs=coeffs)
        if err is None:
            k_sp, err = _spacing(traj, config, ideal, clock_hz, min_spacing_ticks, compiled)
            k = max(k, k_sp)
        if err is None:
            break
        if not time_scale or err.scale is None or not math.isfinite(k):
            raise err
        k *= 1.0 + 1e-6
        k_total *= k
        traj = traj.scaled(k)
        warnings.warn(TimeScaledWarning(f"trajectory slowed down {k_total:.4g}x to fit the limits "
                                        f"({err.reason} at joint {err.joint + 1})"), stacklevel=2)
    else:  # pragma: no cover - scaling converges in one or two rounds
        raise err
    segs = []
    for j in range(3):
        try:
            segs.append(_result(axes[j][1]) if fast else
                        compress_times(j, ideal[j].times, traj.t[0], f, ideal[j].dirs, E, min_sp[j],
                                       compiled=False))
        except SpacingError as exc:  # cannot happen after _spacing; kept as a typed refusal
            t = float(ideal[j].times[exc.step])
            raise StepRateError("steps closer than the pulse limit", t=t, joint=j,
                                sample=_nearest_sample(traj, t)) from None
    end = np.floor(config.to_steps(traj.q[-1]) + 0.5).astype(np.int64)
    for j in range(3):  # carried fractions: the net pulses are the rounded target, exactly
        assert ideal[j].net_steps == int(end[j] - want[j]), "net steps differ from the rounded target"
    return Plan(traj, k_total, int(clock_hz), config.max_early_s, ideal, tuple(segs),
                tuple(int(v) for v in want), tuple(int(v) for v in end))


def _result(r):
    """The value of an (ok, value-or-exception) pair, raising the exception here."""
    ok, v = r
    if not ok:
        raise v
    return v


def _axes_in_two_threads(traj, coeffs, spu, seg_args, beside):
    """Ideal steps and (speculatively) segments of the three axes on this thread and one more.

    Returns ([(ideal, segments) per axis], beside()), each an (ok, value-or-exception)
    pair.  The kernels release the GIL; ``beside`` (the dynamic check) runs on this
    thread first.  The tasks are the three axes' ideal steps and, queued as each of
    those ends, that axis's segments; whichever thread is free takes the next one, so
    that neither is left with two whole axes, and no thread waits for the other's task
    (a busy machine may not run the other thread for a while).  Everything is computed
    before any check is applied: plan() raises the refusals in the reference's order
    (limits, dynamics, spacing; axis by axis), and a refused attempt discards the
    segments.
    """
    E, min_sp, f = seg_args
    ist = [None, None, None]
    seg = [None, None, None]
    todo = queue.SimpleQueue()
    for j in range(3):
        todo.put((0, j))

    def steps(j):
        try:
            ist[j] = (True, ideal_steps(traj.t, coeffs[:, j], spu[j], traj.q[:, j]))
        except Exception as exc:                # re-raised by plan() in the reference's order
            ist[j] = (False, exc)
            seg[j] = ist[j]
            return
        todo.put((1, j))

    def segments(j):
        a = ist[j][1]
        try:
            seg[j] = (True, compress_times(j, a.times, traj.t[0], f, a.dirs, E, min_sp[j]))
        except Exception as exc:
            seg[j] = (False, exc)

    def drain():
        while True:
            try:
                kind, j = todo.get_nowait()
            except queue.Empty:
                return
            (segments if kind else steps)(j)

    worker = threading.Thread(target=drain, name="plan-axes", daemon=True)
    worker.start()
    try:
        got = (True, beside())
    except Exception as exc:                    # e.g. the core's IK refusing a pose: after the limits
        got = (False, exc)
    finally:
        drain()
        worker.join()
        drain()                                 # segments queued by the worker's last ideal steps
    return [(ist[j], seg[j]) for j in range(3)], got


def _min_spacing(config, clock_hz, override):
    if override is not None:
        return [int(override)] * 3
    return [protocol.min_step_spacing_ticks(clock_hz, a.max_step_rate_hz) for a in config.axes]


def _min_gap(times, clock_hz, compiled):
    """(shortest ideal spacing in ticks, its index) = np.diff(times) * clock_hz's min and argmin."""
    if compiled and HAVE_NUMBA:
        d, n = min_gap(times, float(clock_hz))
        return np.float64(d), int(n)
    d = np.diff(times) * clock_hz
    return d.min(), int(np.argmin(d))


def _spacing(traj, config, ideal, clock_hz, override, compiled=True):
    """Exact check: the ideal spacing must leave one tick above the board's pulse limit."""
    min_sp = _min_spacing(config, clock_hz, override)
    k_need, err = 1.0, None
    for j, ist in enumerate(ideal):
        if ist.times.size < 2:
            continue
        d_min, n = _min_gap(ist.times, clock_hz, compiled)
        need = min_sp[j] + 1.0
        if d_min < need:
            k = need / d_min
            if err is None:
                t = float(ist.times[n + 1])
                err = StepRateError("steps closer than the pulse limit", sample=_nearest_sample(traj, t), t=t,
                                    joint=j, value=float(clock_hz / d_min),
                                    limit=float(clock_hz / need), unit="steps/s", scale=k)
            k_need = max(k_need, k)
    return k_need, err


__all__ = ["Plan", "plan", "TimeScaledWarning", "IdealSteps", "SpacingError"]
