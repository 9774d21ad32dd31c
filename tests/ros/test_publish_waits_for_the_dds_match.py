"""qos.wait_until_matched: a trajectory is published only once the writer has matched every
subscription the ROS graph shows (a volatile reader the graph shows but DDS has not matched
yet would lose it for good)."""
import time
from contextlib import contextmanager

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


@contextmanager
def _one_matched_reader(ctx, topic):
    """A latched writer and one default reader on ``topic``, the graph showing it: (writer node, reader node, writer)."""
    pub_node = rclpy.create_node(f"pub_{topic}", context=ctx)
    sub_node = rclpy.create_node(f"sub_{topic}", context=ctx)
    try:
        pub = pub_node.create_publisher(JointTrajectory, topic, latched_qos())
        sub_node.create_subscription(JointTrajectory, topic, lambda m: None, subscription_qos())
        _graph_shows(pub_node, topic, 1)
        yield pub_node, sub_node, pub
    finally:
        pub_node.destroy_node()
        sub_node.destroy_node()


def _times_out(pub_node, pub, **kw):
    t0 = time.monotonic()
    assert not wait_until_matched(pub_node, pub, timeout_s=0.3, **kw)
    assert 0.3 <= time.monotonic() - t0 < 2.0


def test_a_matched_reader_passes_at_once_and_an_unmatchable_one_times_out(ros_context):
    with _one_matched_reader(ros_context, "jt") as (pub_node, sub_node, pub):
        assert wait_until_matched(pub_node, pub, timeout_s=10.0)
        # a reader asking for a 1 s liveliness lease cannot match a writer offering an infinite one
        strict = QoSProfile(depth=1, liveliness=QoSLivelinessPolicy.AUTOMATIC,
                            liveliness_lease_duration=Duration(seconds=1))
        sub_node.create_subscription(JointTrajectory, "jt", lambda m: None, strict)
        _graph_shows(pub_node, "jt", 2)
        _times_out(pub_node, pub)


def test_a_count_known_from_elsewhere_is_waited_for_even_when_the_graph_shows_fewer(ros_context):
    # a child process's graph can lag the runner's: the runner passes its own count
    # (the producers' min_subscribers parameter)
    with _one_matched_reader(ros_context, "jt_min") as (pub_node, sub_node, pub):
        assert wait_until_matched(pub_node, pub, timeout_s=10.0, minimum=1)
        _times_out(pub_node, pub, minimum=2)
        sub_node.create_subscription(JointTrajectory, "jt_min", lambda m: None, subscription_qos())
        assert wait_until_matched(pub_node, pub, timeout_s=10.0, minimum=2)
