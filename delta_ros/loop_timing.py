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

from collections import deque


class LoopAccounting:
    """The bookkeeping above, with work per call bounded by what it is given.

    A wall-clock loop calls ``settle(now)`` often (every few ticks): steps are scored in the
    order they happened and old entries are dropped from the left of their queues, so no call
    walks the whole history (a 1 Hz settle over every pending entry cost the 1 kHz loop
    milliseconds, i.e. missed cycles, once a second).
    """

    def __init__(self, settle_s: float = 0.2, recent: int = 5000):
        import numpy as np
        self.settle_s = settle_s
        self._recent = np.zeros(recent)  # the last latencies, a ring (diagnostics' percentiles)
        self._n_latencies = 0
        self._pub = {}           # state stamp -> wall time published
        self._recv = {}          # command values -> wall times received (a held robot repeats them)
        self._ident = {}         # command values -> stamps of the states they answer
        self._steps = deque()    # (state stamp, applied values or None, wall time of the step)
        self._pub_order = deque()    # (stamp, wall): what to forget first
        self._recv_order = deque()   # (values, wall)
        self._ident_order = deque()  # (values, stamp)
        self.cycles = 0
        self.missed = 0
        self.latencies_s = []
        self.missed_stamps = []  # stamps of the missed cycles (for plots and diagnosis)
        self.step_stamps = []    # stamps of every scored cycle
        self.latency_stamps = [] # the state each latency belongs to
        self._paired = set()     # stamps whose latency is recorded

    def state_published(self, stamp_ns: int, wall: float) -> None:
        if stamp_ns not in self._pub:
            self._pub[stamp_ns] = wall
            self._pub_order.append((stamp_ns, wall))

    def command_received(self, values: tuple, wall: float) -> None:
        self._recv.setdefault(values, []).append(wall)
        self._recv_order.append((values, wall))
        for s in self._ident.get(values, ()):
            self._pair(values, s)

    def command_identified(self, values: tuple, stamp_ns: int) -> None:
        self._ident.setdefault(values, set()).add(stamp_ns)
        self._ident_order.append((values, stamp_ns))
        self._pair(values, stamp_ns)

    def _pair(self, values, stamp) -> None:
        if stamp in self._paired or stamp not in self._pub:
            return
        pub = self._pub[stamp]
        after = [w for w in self._recv.get(values, ()) if w >= pub]
        if after:
            self._paired.add(stamp)
            lat = min(after) - pub
            self.latencies_s.append(lat)
            self.latency_stamps.append(stamp)
            self._recent[self._n_latencies % len(self._recent)] = lat
            self._n_latencies += 1

    def recent_percentiles(self, qs) -> list | None:
        """Percentiles ``qs`` (0–100, numpy's linear method) of the last ``recent`` latencies, s
        (None before the first).  A 1 Hz diagnostics round in the loop's thread must not take a
        millisecond: no list → array copy, one partition."""
        import numpy as np
        n = min(self._n_latencies, len(self._recent))
        if not n:
            return None
        pos = [(n - 1) * q / 100.0 for q in qs]
        kth = sorted({k for h in pos for k in (int(h), min(int(h) + 1, n - 1))})
        a = np.partition(self._recent[:n], kth)
        return [float(a[int(h)] + (h - int(h)) * (a[min(int(h) + 1, n - 1)] - a[int(h)])) for h in pos]

    def step_applied(self, stamp_ns: int, values: tuple | None, wall: float) -> None:
        self._steps.append((stamp_ns, values, wall))

    def settle(self, now: float | None = None) -> None:
        """Score the steps old enough for their identification to have arrived (all if now is None).

        A step is on time when the torque applied over it equals the controller's answer to
        the state it starts from (a held robot answers many states with the same torque).
        """
        steps = self._steps
        while steps and (now is None or now - steps[0][2] >= self.settle_s):
            stamp, values, _ = steps.popleft()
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
        if now is not None:
            self._forget(now - 10 * self.settle_s)

    def _forget(self, old: float) -> None:
        """Drop what was published or received before ``old`` (long scored by then)."""
        pubs = self._pub_order
        while pubs and pubs[0][1] < old:
            stamp, _ = pubs.popleft()
            self._pub.pop(stamp, None)
            self._paired.discard(stamp)
        recv = self._recv_order
        while recv and recv[0][1] < old:
            values, _ = recv.popleft()
            ws = self._recv.get(values)
            if ws:
                ws.pop(0)            # received in order: the oldest is first
                if not ws:
                    del self._recv[values]
        first = pubs[0][0] if pubs else None
        idents = self._ident_order
        while idents and (first is None or idents[0][1] < first):
            values, stamp = idents.popleft()
            ss = self._ident.get(values)
            if ss is not None:
                ss.discard(stamp)
                if not ss:
                    del self._ident[values]

    def window(self, start_ns: int, end_ns: int) -> tuple:
        """(cycles, missed, latencies) of the cycles that start in [start_ns, end_ns)."""
        import numpy as np
        st = np.asarray(self.step_stamps, dtype=np.int64)
        ms = np.asarray(self.missed_stamps, dtype=np.int64)
        ls = np.asarray(self.latency_stamps, dtype=np.int64)
        lat = np.asarray(self.latencies_s, dtype=float)
        inside = lambda a: (a >= start_ns) & (a < end_ns)  # noqa: E731
        return int(inside(st).sum()), int(inside(ms).sum()), lat[inside(ls)] if ls.size else lat[:0]
