"""PC <-> Main board link for the Delta robots: protocol, planner, host Board, emulator.

See hardware/PROTOCOL.md for the wire protocol and docs/hardware.md
for the command line (``delta-hw``) and the ``Board`` API.
"""
from .axis import AxisConfig, BoardConfig
from .board import Board, BoardStatus, Identity, RunReport, StreamJob
from .emulator import BoardCore, Emulator
from .errors import (AccelerationError, BoardError, BoardFaultError, ConfigError, HardwareError,
                     JointLimitError, LinkError, LinkLostError, PortBusyError, ProtocolError, RefusedError,
                     StartMismatchError, StepRateError, TorqueLimitError, TrajectoryInputError)
from .joint_trajectory import JointTrajectory
from .planner import Plan, TimeScaledWarning, plan

__all__ = [
    "AxisConfig", "BoardConfig", "Board", "BoardStatus", "Identity", "RunReport", "StreamJob",
    "BoardCore", "Emulator", "JointTrajectory", "Plan", "TimeScaledWarning", "plan",
    "AccelerationError", "BoardError", "BoardFaultError", "ConfigError", "HardwareError",
    "JointLimitError", "LinkError", "LinkLostError", "PortBusyError", "ProtocolError", "RefusedError",
    "StartMismatchError", "StepRateError", "TorqueLimitError", "TrajectoryInputError",
]
