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
        self._recv = {}          # command values -> wall time first received
        self._ident = {}         # command values -> state stamp it answers
        self._steps = []         # (state stamp, applied values or None, wall time of the step)
        self.cycles = 0
        self.missed = 0
        self.latencies_s = []
        self._paired = set()

    def state_published(self, stamp_ns: int, wall: float) -> None:
        self._pub.setdefault(stamp_ns, wall)

    def command_received(self, values: tuple, wall: float) -> None:
        if values not in self._recv:
            self._recv[values] = wall
            self._pair(values)

    def command_identified(self, values: tuple, stamp_ns: int) -> None:
        self._ident[values] = stamp_ns
        self._pair(values)

    def _pair(self, values) -> None:
        s = self._ident.get(values)
        if s is None or values not in self._recv or values in self._paired or s not in self._pub:
            return
        self._paired.add(values)
        self.latencies_s.append(self._recv[values] - self._pub[s])

    def step_applied(self, stamp_ns: int, values: tuple | None, wall: float) -> None:
        self._steps.append((stamp_ns, values, wall))

    def settle(self, now: float | None = None) -> None:
        """Score the steps old enough for their identification to have arrived (all if now is None)."""
        keep = []
        for stamp, values, wall in self._steps:
            if now is not None and now - wall < self.settle_s:
                keep.append((stamp, values, wall))
                continue
            self.cycles += 1
            if values is None:
                self.missed += 1
                continue
            answered = self._ident.get(values)
            if answered is None:     # unidentified: received after the state went out?
                ok = self._recv.get(values, -1.0) >= self._pub.get(stamp, float("inf"))
            else:
                ok = answered == stamp
            if not ok:
                self.missed += 1
        self._steps = keep
        if now is not None and len(self._pub) > 20000:
            self._prune(now)

    def _prune(self, now: float) -> None:
        old = now - 10 * self.settle_s
        self._pub = {s: w for s, w in self._pub.items() if w >= old}
        recent = {v for v, w in self._recv.items() if w >= old}
        self._recv = {v: self._recv[v] for v in recent}
        self._ident = {v: s for v, s in self._ident.items() if v in recent}
        self._paired &= recent
