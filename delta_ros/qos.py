"""QoS profiles of the suite's topics (one place, documented in the README).

control: joint_states, effort_commands, tracking_error, platform_pose —
    reliable, volatile, keep last 10 (a lock-step loop must not lose a message).
latched: platform_trajectory, joint_trajectory — published reliable, transient
    local, keep last 1, so a transient-local subscriber started later (RViz,
    ``ros2 topic echo --qos-durability transient_local``, a recorder) still
    gets the current trajectory.
subscriptions: every subscription, also of the latched topics, is reliable and
    VOLATILE (keep last 10): a publisher with the default QoS (what
    ``ros2 topic pub`` and rclcpp/rclpy clients use: reliable, volatile, depth
    10) matches it — a transient-local subscription would not match a volatile
    publisher ("incompatible QoS ... DURABILITY").  The price: a node started
    after a trajectory was published does not get it; the runner and
    ``delta_ros.Pipeline`` start the consumers first.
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


def subscription_qos(depth: int = 10) -> QoSProfile:
    """Reliable, volatile, keep last ``depth``: accepts default-QoS and latched publishers."""
    return control_qos(depth)


def wait_until_matched(node, pub, timeout_s: float = 2.0, minimum: int = 0) -> bool:
    """Before publishing a trajectory: wait (≤ ``timeout_s``) until ``pub`` has matched every
    subscription the ROS graph shows on its topic, and at least ``minimum``; True if it has.

    The graph comes from discovery messages and can run ahead of the DDS match, or behind it:
    a volatile subscription this writer has not matched yet would lose the sample for good
    (seen between two child processes on a loaded machine: the runner waited 60 s for a joint
    trajectory that had gone out before its reader was matched).  ``minimum`` is the count a
    caller knows from elsewhere (the runner's own graph: the node's ``min_subscribers``
    parameter).  The wait polls DDS state, not the executor, and is over at once in the usual
    case.
    """
    import time
    end = time.monotonic() + timeout_s
    while pub.get_subscription_count() < max(minimum, node.count_subscribers(pub.topic_name)):
        if time.monotonic() > end:
            return False
        time.sleep(0.002)
    return True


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
