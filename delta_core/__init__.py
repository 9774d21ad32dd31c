"""delta_core: kinematics, dynamics, control and simulation of 3RUS / 3PUS Delta robots.

No ROS imports here: the ROS nodes in ``delta_ros`` wrap this package.
"""
from .robot import RobotDescription, Drive, load_robot, preset_names  # noqa: F401
from .errors import (DeltaError, DescriptionError, KinematicsError, UnreachableError,  # noqa: F401
                     SingularityError, InputError)

__version__ = "0.1.0"
