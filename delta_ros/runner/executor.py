"""Spinning a one-process pipeline: the per-cycle nodes apart from the rest."""
from __future__ import annotations

import time


class HotColdExecutor:
    """Two single-threaded executors spun from one thread.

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
