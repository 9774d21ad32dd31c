"""`ros2 launch delta_ros hardware.launch.py [name:=value ...]`: `delta-ros run hardware` as a launch file.

The arguments and what each node gets: delta_ros/launch_description.py
(`ros2 launch delta_ros hardware.launch.py --show-args` lists them).
"""
from delta_ros.launch_description import generate_launch_description as _describe


def generate_launch_description():
    return _describe("hardware")
