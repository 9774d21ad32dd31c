"""delta_ros: ROS 2 Jazzy nodes wrapping the numeric core (``delta_core``) and the
stepper-board link (``hardware``).

The nodes are thin: they move messages and parameters; the core does the maths.
Importing this package does not import rclpy; the node modules do.
"""

__all__ = ["NODE_NAMES"]

# The runnable nodes, by the name `delta-ros node NAME` takes (an immutable tuple).
NODE_NAMES = ("trajectory_generator", "inverse_kinematics", "controller", "simulator",
              "stepper_bridge")
