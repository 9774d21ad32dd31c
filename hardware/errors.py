"""Typed errors of the hardware link: each says what was wrong and where.

Refusals name the sample (and its time), the joint and the margin; link and
board errors name the port, the fault code and the axis.  All derive from
``delta_core.errors.DeltaError`` so that callers can catch the suite's errors
in one place.
"""
from __future__ import annotations

from delta_core.errors import DeltaError


class HardwareError(DeltaError):
    """Base class of every error of the ``hardware`` package."""


class ProtocolError(HardwareError, ValueError):
    """A frame or message that does not follow hardware/PROTOCOL.md."""


class ConfigError(HardwareError, ValueError):
    """A bad axis / board / emulator parameter (names the field)."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class TrajectoryInputError(HardwareError, ValueError):
    """A joint trajectory (array or CSV) that cannot be used: names row/column."""


class RefusedError(HardwareError, ValueError):
    """A trajectory refused before anything was sent.

    ``sample``/``t`` locate the first offending sample, ``joint`` is 0-based
    (the message prints it 1-based), ``value``/``limit`` the offending figure
    and the limit in the units given by ``unit``, ``margin = limit - |value|``
    (negative), ``scale`` the time-scaling factor that would make it feasible
    (None when no scaling can help, e.g. a joint limit).
    """

    quantity = "value"

    def __init__(self, reason: str, *, sample=None, t=None, joint=None, value=None,
                 limit=None, unit: str = "", scale: float | None = None):
        self.reason = reason
        self.sample = sample
        self.t = t
        self.joint = joint
        self.value = value
        self.limit = limit
        self.unit = unit
        self.scale = scale
        self.margin = None if value is None or limit is None else abs(limit) - abs(value)
        where = []
        if joint is not None:
            where.append(f"joint {joint + 1}")
        if sample is not None:
            where.append(f"sample {sample}")
        if t is not None:
            where.append(f"t={t:.6g} s")
        msg = reason + (" at " + ", ".join(where) if where else "")
        if value is not None and limit is not None:
            msg += (f": {self.quantity} {value:.6g} {unit}, limit {limit:.6g} {unit}"
                    f" (margin {self.margin:.4g} {unit})")
        if scale is not None:
            msg += f"; slowing the trajectory down {scale:.4g}x would fit (time_scale=True / --time-scale)"
        super().__init__(msg)


class JointLimitError(RefusedError):
    quantity = "position"


class StepRateError(RefusedError):
    quantity = "step rate"


class AccelerationError(RefusedError):
    quantity = "acceleration"


class TorqueLimitError(RefusedError):
    quantity = "torque"


class StartMismatchError(HardwareError, ValueError):
    """The trajectory does not start where the board's axes are."""


class LinkError(HardwareError, OSError):
    """The serial link failed (cannot open, lost, timed out)."""


class PortBusyError(LinkError):
    """The serial port is held by another host (it is opened exclusively)."""


class LinkLostError(LinkError):
    """No valid frame from the board within the link timeout."""


class BoardError(HardwareError):
    """The board refused a command (an ``error`` reply): code and axis."""

    def __init__(self, code: int, name: str, axis: int | None, detail: int, command: str):
        self.code = code
        self.name = name
        self.axis = axis
        self.detail = detail
        self.command = command
        ax = f" (axis {axis + 1})" if axis is not None and axis >= 0 else ""
        super().__init__(f"board refused '{command}': {name}{ax}, detail {detail}")


class BoardFaultError(HardwareError):
    """The board latched a fault (watchdog, underrun, late segment, ...)."""

    def __init__(self, code: int, name: str, axis: int | None, positions_steps=None):
        self.code = code
        self.name = name
        self.axis = axis
        self.positions_steps = positions_steps
        ax = f" on axis {axis + 1}" if axis is not None and axis >= 0 else ""
        pos = f"; positions {list(positions_steps)} steps" if positions_steps is not None else ""
        super().__init__(f"board fault {name}{ax}: motion stopped, fault latched until cleared{pos}")
