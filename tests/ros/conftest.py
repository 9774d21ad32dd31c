"""Fixtures for tests that start real rclpy nodes over Fast DDS on loopback.

Every test gets its own ROS domain (an exclusive lease, so xdist workers and
concurrent runs never share one) and its own rclpy Context; nodes under test
and the test's own driver node are created in that context and spun by an
executor of that context.
"""
from __future__ import annotations

import os
import time

import pytest

from delta_ros.dds import ensure_loopback
from delta_ros.domain import lease_domain

ensure_loopback()

import rclpy  # noqa: E402  (after the DDS profile is set)
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402


@pytest.fixture
def ros_domain(monkeypatch):
    seed = os.environ.get("PYTEST_XDIST_WORKER", "master")
    with lease_domain(seed) as lease:
        # child processes started by a test inherit the domain
        monkeypatch.setenv("ROS_DOMAIN_ID", str(lease.domain_id))
        yield lease.domain_id


@pytest.fixture
def ros_context(ros_domain):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Spinner:
    """An executor in the test's context with a bounded wait helper."""

    def __init__(self, context):
        self.executor = SingleThreadedExecutor(context=context)
        self.context = context
        self.nodes = []

    def add(self, *nodes):
        for n in nodes:
            self.executor.add_node(n)
            self.nodes.append(n)
        return nodes[0] if len(nodes) == 1 else nodes

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def until(self, predicate, timeout: float = 5.0, what: str = "condition") -> None:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()


@pytest.fixture
def spinner(ros_context):
    sp = Spinner(ros_context)
    try:
        yield sp
    finally:
        sp.close()


@pytest.fixture(scope="session", autouse=True)
def planner_kernels_compiled():
    """Load the hardware planner's compiled kernels once per worker, before any test's timed wait.

    The bridge's configure runs them first; on a cold numba cache (a clean clone, or a kernel
    just edited) that is a compile of up to a minute on a loaded machine, which no transition
    or topic wait should have to cover.  The examples' child processes then load them from the
    cache this leaves."""
    try:
        from delta_core import load_robot
        from delta_ros.nodes.stepper_bridge import warm_up_planner
        from hardware.stepping import warm_kernels
    except ImportError:           # no hardware package: no bridge tests either
        return
    warm_kernels()
    warm_up_planner(load_robot("3rus"))
