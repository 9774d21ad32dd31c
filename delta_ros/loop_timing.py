"""Loop latency and missed cycles of a wall-clock control loop, as the actuator sees them.

``effort_commands`` carries no stamp (forward_command_controller's
convention), so on its own a command cannot say which state it answers: a
late command would look like a fast answer to the next state.  The
controller also publishes ``tracking_error`` with the state's stamp and the
very same effort values, which identifies each command exactly.  This
accounting pairs them:

* latency of state k: wall time from publishing state k to receiving the
  command that answers it;
* cycle k (the step from state k to k+1) is *missed* when the torque
  applied over it is not the answer to state k (none had arrived yet, or
  only an older one).

Without identification (a controller that does not publish
``tracking_error``) a command received after state k was published is taken
to answer it.  No ROS imports: plain bookkeeping.
"""
from __future__ import annotations


class LoopAccounting:
    def __init__(self, settle_s: float = 0.2):
        self.settle_s = settle_s
        self._pub = {}           # state stamp -> wall time published
        self._recv = {}          # command values -> wall times received (a held robot repeats them)
        self._ident = {}         # command values -> stamps of the states they answer
        self._steps = []         # (state stamp, applied values or None, wall time of the step)
        self.cycles = 0
        self.missed = 0
        self.latencies_s = []
        self.missed_stamps = []  # stamps of the missed cycles (for plots and diagnosis)
        self.step_stamps = []    # stamps of every scored cycle
        self.latency_stamps = [] # the state each latency belongs to
        self._paired = set()     # stamps whose latency is recorded

    def state_published(self, stamp_ns: int, wall: float) -> None:
        self._pub.setdefault(stamp_ns, wall)

    def command_received(self, values: tuple, wall: float) -> None:
        self._recv.setdefault(values, []).append(wall)
        for s in self._ident.get(values, ()):
            self._pair(values, s)

    def command_identified(self, values: tuple, stamp_ns: int) -> None:
        self._ident.setdefault(values, set()).add(stamp_ns)
        self._pair(values, stamp_ns)

    def _pair(self, values, stamp) -> None:
        if stamp in self._paired or stamp not in self._pub:
            return
        pub = self._pub[stamp]
        after = [w for w in self._recv.get(values, ()) if w >= pub]
        if after:
            self._paired.add(stamp)
            self.latencies_s.append(min(after) - pub)
            self.latency_stamps.append(stamp)

    def step_applied(self, stamp_ns: int, values: tuple | None, wall: float) -> None:
        self._steps.append((stamp_ns, values, wall))

    def settle(self, now: float | None = None) -> None:
        """Score the steps old enough for their identification to have arrived (all if now is None).

        A step is on time when the torque applied over it equals the controller's answer to
        the state it starts from (a held robot answers many states with the same torque).
        """
        keep = []
        for stamp, values, wall in self._steps:
            if now is not None and now - wall < self.settle_s:
                keep.append((stamp, values, wall))
                continue
            self.cycles += 1
            self.step_stamps.append(stamp)
            if values is None:
                ok = False
            elif values in self._ident:
                ok = stamp in self._ident[values]
            else:                    # unidentified: received after the state went out?
                ok = any(w >= self._pub.get(stamp, float("inf")) for w in self._recv.get(values, ()))
            if not ok:
                self.missed += 1
                self.missed_stamps.append(stamp)
        self._steps = keep
        if now is not None and len(self._pub) > 20000:
            self._prune(now)

    def _prune(self, now: float) -> None:
        old = now - 10 * self.settle_s
        self._pub = {s: w for s, w in self._pub.items() if w >= old}
        recv = {}
        for v, ws in self._recv.items():
            ws = [w for w in ws if w >= old]
            if ws:
                recv[v] = ws
        self._recv = recv
        self._ident = {v: {s for s in ss if s in self._pub} for v, ss in self._ident.items() if v in recv}
        self._paired = {s for s in self._paired if s in self._pub}

    def window(self, start_ns: int, end_ns: int) -> tuple:
        """(cycles, missed, latencies) of the cycles that start in [start_ns, end_ns)."""
        import numpy as np
        st = np.asarray(self.step_stamps, dtype=np.int64)
        ms = np.asarray(self.missed_stamps, dtype=np.int64)
        ls = np.asarray(self.latency_stamps, dtype=np.int64)
        lat = np.asarray(self.latencies_s, dtype=float)
        inside = lambda a: (a >= start_ns) & (a < end_ns)  # noqa: E731
        return int(inside(st).sum()), int(inside(ms).sum()), lat[inside(ls)] if ls.size else lat[:0]
