"""The ROS test fixtures (tests/ros/conftest.py) and helpers, for the hostile ROS tests here.

Loaded by path: pytest shows a conftest's fixtures only to its own folder.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

_ROS = Path(__file__).resolve().parent.parent / "ros"


def _load(name: str, file: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, _ROS / file)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


_conf = _load("hostile_ros_conftest", "conftest.py")
ros_domain, ros_context, spinner = _conf.ros_domain, _conf.ros_context, _conf.spinner
Driver = _load("helpers", "helpers.py").Driver
