"""QoS profiles of the suite's topics (one place, documented in the README).

control: joint_states, effort_commands, tracking_error, platform_pose —
    reliable, volatile, keep last 10 (a lock-step loop must not lose a message).
latched: platform_trajectory, joint_trajectory — reliable, transient local,
    keep last 1, so a node started later still gets the current trajectory.
"""
from __future__ import annotations

from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy)


def control_qos(depth: int = 10) -> QoSProfile:
    return QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    return QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1,
                      reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


def hot_pub_events():
    """No QoS-event handlers on a per-cycle publisher.

    rclpy adds an 'incompatible QoS' handler to every publisher and
    subscription by default; each is one more entity the executor puts in its
    wait set on every spin, which on the lock-step loop costs ~40 % of the
    throughput.  The per-cycle topics go without (a QoS mismatch there shows
    as a loop that never starts, which the runner reports).
    """
    from rclpy.event_handler import PublisherEventCallbacks
    return PublisherEventCallbacks(use_default_callbacks=False)


def hot_sub_events():
    """See hot_pub_events."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    return SubscriptionEventCallbacks(use_default_callbacks=False)
