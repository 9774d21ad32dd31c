"""qos.wait_until_matched: a trajectory is published only once the writer has matched every
subscription the ROS graph shows (a volatile reader the graph shows but DDS has not matched
yet would lose it for good)."""
import time

import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSLivelinessPolicy, QoSProfile
from trajectory_msgs.msg import JointTrajectory

from delta_ros.qos import latched_qos, subscription_qos, wait_until_matched


def _graph_shows(node, topic, n, timeout=10.0):
    end = time.monotonic() + timeout
    while node.count_subscribers(topic) < n:
        assert time.monotonic() < end, f"the graph never showed {n} subscribers on {topic}"
        time.sleep(0.01)


def test_a_matched_reader_passes_at_once_and_an_unmatchable_one_times_out(ros_context):
    pub_node = rclpy.create_node("pub_side", context=ros_context)
    sub_node = rclpy.create_node("sub_side", context=ros_context)
    try:
        pub = pub_node.create_publisher(JointTrajectory, "jt", latched_qos())
        sub_node.create_subscription(JointTrajectory, "jt", lambda m: None, subscription_qos())
        _graph_shows(pub_node, "jt", 1)
        assert wait_until_matched(pub_node, pub, timeout_s=10.0)
        # a reader asking for a 1 s liveliness lease cannot match a writer offering an infinite one
        strict = QoSProfile(depth=1, liveliness=QoSLivelinessPolicy.AUTOMATIC,
                            liveliness_lease_duration=Duration(seconds=1))
        sub_node.create_subscription(JointTrajectory, "jt", lambda m: None, strict)
        _graph_shows(pub_node, "jt", 2)
        t0 = time.monotonic()
        assert not wait_until_matched(pub_node, pub, timeout_s=0.3)
        assert 0.3 <= time.monotonic() - t0 < 2.0
    finally:
        pub_node.destroy_node()
        sub_node.destroy_node()


def test_a_count_known_from_elsewhere_is_waited_for_even_when_the_graph_shows_fewer(ros_context):
    # a child process's graph can lag the runner's: the runner passes its own count
    # (the producers' min_subscribers parameter)
    pub_node = rclpy.create_node("pub_side_min", context=ros_context)
    sub_node = rclpy.create_node("sub_side_min", context=ros_context)
    try:
        pub = pub_node.create_publisher(JointTrajectory, "jt_min", latched_qos())
        sub_node.create_subscription(JointTrajectory, "jt_min", lambda m: None, subscription_qos())
        _graph_shows(pub_node, "jt_min", 1)
        assert wait_until_matched(pub_node, pub, timeout_s=10.0, minimum=1)
        t0 = time.monotonic()
        assert not wait_until_matched(pub_node, pub, timeout_s=0.3, minimum=2)
        assert 0.3 <= time.monotonic() - t0 < 2.0
        sub_node.create_subscription(JointTrajectory, "jt_min", lambda m: None, subscription_qos())
        assert wait_until_matched(pub_node, pub, timeout_s=10.0, minimum=2)
    finally:
        pub_node.destroy_node()
        sub_node.destroy_node()
