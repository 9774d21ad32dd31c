"""Shared helpers of the ROS tests: a driver node that publishes and records."""
from __future__ import annotations

import numpy as np
import rclpy

from delta_ros.qos import control_qos, latched_qos


def sample_circle(center, radius, period, duration, rate_hz, phase=0.0, sign_x=1.0):
    """Exact circle samples (P, dP, ddP) and integer-ns times (test-side reference)."""
    n = int(round(duration * rate_hz)) + 1
    t_ns = np.arange(n, dtype=np.int64) * int(round(1e9 / rate_hz))
    t = t_ns * 1e-9
    w = 2 * np.pi / period
    c = np.asarray(center, float)
    P = c + np.stack((sign_x * radius * np.cos(w * t + phase), radius * np.sin(w * t + phase), 0 * t), 1)
    dP = np.stack((-sign_x * radius * w * np.sin(w * t + phase), radius * w * np.cos(w * t + phase), 0 * t), 1)
    ddP = np.stack((-sign_x * radius * w * w * np.cos(w * t + phase), -radius * w * w * np.sin(w * t + phase),
                    0 * t), 1)
    return t_ns, P, dP, ddP


class Driver:
    """A test node: publishers by topic, and every message received per topic."""

    def __init__(self, context, name="driver"):
        self.node = rclpy.create_node(name, context=context)
        self.pubs = {}
        self.got = {}

    def publisher(self, msg_type, topic, latched=False):
        if topic not in self.pubs:
            self.pubs[topic] = self.node.create_publisher(msg_type, topic,
                                                          latched_qos() if latched else control_qos())
        return self.pubs[topic]

    def listen(self, msg_type, topic, latched=False, qos=None):
        self.got[topic] = []
        self.node.create_subscription(msg_type, topic, self.got[topic].append,
                                      qos or (latched_qos() if latched else control_qos()))
        return self.got[topic]
