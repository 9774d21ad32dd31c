"""delta_ros: ROS 2 Jazzy nodes wrapping the numeric core (``delta_core``) and the
stepper-board link (``hardware``).

The nodes are thin: they move messages and parameters; the core does the maths.
Importing this package does not import rclpy; the node modules do, and so
does ``delta_ros.Pipeline`` (the nodes started from a Python script, see
``delta_ros.pipeline``) when it is first used.
"""

__all__ = ["NODE_NAMES", "Pipeline", "RunOptions"]

# The runnable nodes, by the name `delta-ros node NAME` takes (an immutable tuple).
NODE_NAMES = ("trajectory_generator", "inverse_kinematics", "controller", "simulator",
              "stepper_bridge")


def __getattr__(name):
    # lazy: `import delta_ros` stays free of rclpy
    if name == "Pipeline":
        from .pipeline import Pipeline
        return Pipeline
    if name == "RunOptions":
        from .runner.options import RunOptions
        return RunOptions
    raise AttributeError(f"module 'delta_ros' has no attribute {name!r}")
