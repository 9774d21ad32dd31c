"""Spinning a one-process pipeline: which executor, and how it is spun.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set from every entity of
its nodes on every wait and walks them in Python: measured here, one wait
costs ~0.3–1 ms whatever the message, two waits per lock-step cycle, which
was most of the ROS cost of a cycle.  rclpy (Jazzy 7.1 and later) ships the
C++ ``EventsExecutor`` (``rclpy.experimental``): DDS listeners push events
into a queue and the executor dispatches them from C++, so an event costs
the callback and little else (a bare ping-pong runs 6–10× faster on it).
``make_executor`` uses it when present and falls back to ``HotColdExecutor``
(two wait-set executors, the per-cycle nodes apart) on an older rclpy.
"""
from __future__ import annotations

import time


def events_executor_class():
    """rclpy's EventsExecutor, or None when this rclpy has none (or ``DELTA_ROS_EXECUTOR=waitset``)."""
    import os
    if os.environ.get("DELTA_ROS_EXECUTOR", "").lower() == "waitset":
        return None
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return None
    return EventsExecutor


class EventsLoopExecutor:
    """All the pipeline's nodes on one rclpy EventsExecutor.

    Its events are dispatched in arrival order whatever node they belong to,
    so the per-cycle nodes need no executor of their own (there is no wait
    set to keep small).  ``spin_once`` dispatches events for up to
    ``slice_s`` in C++ (one Python call, not one per event) and returns as
    soon as ``wake()`` is called (the wall-clock loop's predicate checks).
    """

    def __init__(self, context, slice_s: float = 0.005, tail_s: float = 0.0002):
        from rclpy.task import Future
        cls = events_executor_class()
        if cls is None:
            raise RuntimeError("this rclpy has no EventsExecutor")
        self.ex = cls(context=context)
        self.slice_s = slice_s
        self.tail_s = tail_s
        self._never = Future()          # spin_until_future_complete with a timeout: a time slice
        self._nodes = []
        self._ticker = None
        self.realtime = None            # the spinning thread's real-time priority (see spin_once)

    def set_ticker(self, ticker) -> bool:
        """Drive a wall-clock simulator's ticks from this loop (see ``spin_once``); True if taken."""
        if ticker.tick_externally():
            self._ticker = ticker
            return True
        return False

    def add_node(self, node, hot: bool = False) -> None:
        self.ex.add_node(node)
        self._nodes.append(node)

    def remove_node(self, node) -> None:
        if node in self._nodes:
            self.ex.remove_node(node)
            self._nodes.remove(node)

    def spin_once(self, timeout_sec: float = 0.0) -> None:
        """Dispatch events for one slice, or up to the ticker's next deadline and then tick.

        The deadline is met by waiting on the event queue until ``tail_s`` before it (events
        keep being dispatched meanwhile) and spinning on the clock for the rest: a timed
        wait alone wakes up to ~0.1 ms late, a busy wait alone would burn a core.
        """
        due = self._ticker.next_tick_at() if self._ticker is not None else None
        if due is not None and self.realtime is None:
            self.realtime = RealtimePriority()
        if due is None:
            self.ex.spin_until_future_complete(self._never, timeout_sec=self.slice_s)
            return
        wait = due - time.perf_counter()
        if wait > self.tail_s:
            self.ex.spin_until_future_complete(self._never, timeout_sec=min(wait - self.tail_s, self.slice_s))
            return
        while time.perf_counter() < due:
            pass
        self._ticker.tick()
        # the state just sent: dispatch what it triggers (the controller's answer, the plant's
        # receipt of it) in the same call, not after a round through the caller's loop
        nxt = self._ticker.next_tick_at()
        rest = self.slice_s if nxt is None else nxt - time.perf_counter() - self.tail_s
        self.ex.spin_until_future_complete(self._never, timeout_sec=min(max(rest, 0.0), self.slice_s))

    def shutdown(self) -> None:
        if self.realtime is not None:
            self.realtime.restore()
        for n in list(self._nodes):
            self.remove_node(n)
        self.ex.shutdown()


class RealtimePriority:
    """SCHED_FIFO for the calling thread while a wall-clock loop runs, where permitted.

    What ros2_control's controller manager does for its update thread: on a machine shared
    with other work, a normal thread is preempted for whole periods; a real-time one is not
    (the kernel still keeps 5 % of each second for everything else, sched_rt_runtime_us).
    Without the permission (no CAP_SYS_NICE / rtprio limit), or with
    ``DELTA_ROS_REALTIME=0`` in the environment, it stays a normal thread and ``granted`` is
    False.  ``restore()`` puts the thread back as it was.
    """

    PRIORITY = 50       # ros2_control's default for its update thread

    def __init__(self, priority: int = PRIORITY):
        import os
        import threading
        self.tid = threading.get_native_id()
        self.granted = False
        if os.environ.get("DELTA_ROS_REALTIME", "1") == "0":
            return
        try:
            self._old = (os.sched_getscheduler(self.tid), os.sched_getparam(self.tid))
            os.sched_setscheduler(self.tid, os.SCHED_FIFO, os.sched_param(priority))
            self.granted = True
        except (AttributeError, OSError):
            pass

    def restore(self) -> None:
        import os
        if self.granted:
            try:
                os.sched_setscheduler(self.tid, *self._old)
            except OSError:
                pass
            self.granted = False


class HotColdExecutor:
    """Two single-threaded executors spun from one thread (an rclpy without EventsExecutor).

    rclpy rebuilds its wait set from every entity of its nodes on each wait,
    so a wait costs more the more nodes, services and subscriptions it
    holds.  The per-cycle nodes (controller, simulator, the observer) get an
    executor of their own; the others (generator, IK, bridge), whose
    callbacks are rare, another that is polled every ``cold_period_s``.
    Each executor is always spun with the same timeout (rclpy starts a new
    wait whenever it changes).  (A background thread for the second one was
    measured to stall the loop more, through the GIL, than polling it.)
    """

    HOT = ("controller", "simulator", "monitor")

    def __init__(self, context, cold_period_s: float = 0.02, hot_timeout_s: float = 0.01):
        from rclpy.executors import SingleThreadedExecutor
        self.hot = SingleThreadedExecutor(context=context)
        self.cold = SingleThreadedExecutor(context=context)
        self.cold_period_s = cold_period_s
        self.hot_timeout_s = hot_timeout_s
        self._last_cold = 0.0
        self._nodes = []

    def set_ticker(self, ticker) -> bool:
        """Not here: a wall-clock simulator keeps its rclpy timer."""
        return False

    def add_node(self, node, hot: bool = False) -> None:
        (self.hot if hot else self.cold).add_node(node)
        self._nodes.append((node, hot))

    def remove_node(self, node) -> None:
        for n, hot in self._nodes:
            if n is node:
                (self.hot if hot else self.cold).remove_node(node)
        self._nodes = [(n, h) for n, h in self._nodes if n is not node]

    def spin_once(self, timeout_sec: float = 0.0) -> None:
        """One round: the hot executor (waits at most hot_timeout_s), then the cold one if due."""
        self.hot.spin_once(timeout_sec=self.hot_timeout_s)
        now = time.perf_counter()
        if now - self._last_cold >= self.cold_period_s:
            self._last_cold = now
            self.cold.spin_once(timeout_sec=0.0)

    def shutdown(self) -> None:
        self.hot.shutdown()
        self.cold.shutdown()


def make_executor(context):
    """The pipeline's executor: EventsLoopExecutor when rclpy has one, else HotColdExecutor."""
    if events_executor_class() is not None:
        return EventsLoopExecutor(context)
    return HotColdExecutor(context)
