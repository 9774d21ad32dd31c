"""Declared, documented, validated node parameters.

Each parameter is a frozen ``Param`` (name, default, description, range or
choices).  ``ParameterSet`` declares them on a node with a ROS
``ParameterDescriptor`` (description, ``FloatingPointRange``/``IntegerRange``
so that ``ros2 param describe`` shows them), then validates every later set
request in two stages: each value against its own ``Param`` and then all
values together through the node's ``build`` function, which turns the
parameter values into the node's (immutable) configuration.  A refused set
keeps the old values and answers with the reason; an accepted one hands the
new configuration to ``apply`` after rclpy has stored the values.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from delta_core.errors import DeltaError, DescriptionError

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)

from rclpy.parameter import Parameter as _RosParameter

_TYPE = _RosParameter.Type
_BIG = sys.float_info.max
_INT_BIG = 2 ** 62


class ParameterError(DeltaError, ValueError):
    """A parameter value was refused (at start-up or on a later set)."""

    def __init__(self, name: str, reason: str):
        self.name = name
        self.reason = reason
        super().__init__(f"parameter '{name}': {reason}")


def _kind(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, (tuple, list)):
        if all(isinstance(v, str) for v in value) and value:
            return "str[]"
        if all(isinstance(v, bool) for v in value) and value:
            return "bool[]"
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value) and value:
            return "int[]"
        return "float[]"
    raise TypeError(f"unsupported parameter value {value!r}")


_ROS_TYPES = {
    "bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
    "float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
    "float[]": ParameterType.PARAMETER_DOUBLE_ARRAY, "int[]": ParameterType.PARAMETER_INTEGER_ARRAY,
    "str[]": ParameterType.PARAMETER_STRING_ARRAY, "bool[]": ParameterType.PARAMETER_BOOL_ARRAY,
}


@dataclass(frozen=True)
class Param:
    """One parameter: its default fixes its type (``1.0`` double, ``1`` integer,
    ``()`` or a tuple of floats a double array).

    ``low``/``high``: inclusive bounds of a number or of every element of an
    array; ``choices``: allowed strings; ``lengths``: allowed array lengths;
    ``kind`` overrides the type guessed from the default (e.g. ``"float[]"``
    for an empty default).
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    lengths: tuple = ()
    read_only: bool = False
    kind: str | None = None

    def __post_init__(self):
        if not self.description:
            raise ValueError(f"parameter {self.name!r} needs a description")
        k = self.kind or _kind(self.default)
        if k not in _ROS_TYPES:
            raise ValueError(f"parameter {self.name!r}: unknown kind {k!r}")
        object.__setattr__(self, "kind", k)
        if isinstance(self.default, list):
            object.__setattr__(self, "default", tuple(self.default))
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise ValueError(f"parameter {self.name!r}: low {self.low} > high {self.high}")
        reason = self.check(self.default)
        if reason:
            raise ValueError(f"parameter {self.name!r}: default {self.default!r} {reason}")

    @property
    def ros_type(self) -> int:
        return _ROS_TYPES[self.kind]

    def descriptor(self) -> ParameterDescriptor:
        extra = []
        if self.choices:
            extra.append("one of: " + ", ".join(self.choices))
        if self.lengths:
            extra.append("length " + " or ".join(str(n) for n in self.lengths))
        if self.kind.endswith("[]") and (self.low is not None or self.high is not None):
            extra.append(f"each element in [{self.low}, {self.high}]")
        d = ParameterDescriptor(name=self.name, type=self.ros_type, description=self.description,
                                additional_constraints="; ".join(extra), read_only=self.read_only)
        if self.kind == "float" and (self.low is not None or self.high is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(-_BIG if self.low is None else self.low),
                to_value=float(_BIG if self.high is None else self.high), step=0.0)]
        elif self.kind == "int" and (self.low is not None or self.high is not None):
            d.integer_range = [IntegerRange(
                from_value=int(-_INT_BIG if self.low is None else self.low),
                to_value=int(_INT_BIG if self.high is None else self.high), step=1)]
        return d

    def check(self, value) -> str | None:
        """The reason ``value`` is not acceptable, or None."""
        k = self.kind
        if k == "bool":
            return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
        if k == "str":
            if not isinstance(value, str):
                return f"must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"must be one of {', '.join(self.choices)}; got {value!r}"
            return None
        if k in ("int", "float"):
            ok = isinstance(value, int) if k == "int" else isinstance(value, (int, float))
            if not ok or isinstance(value, bool):
                return f"must be {'an integer' if k == 'int' else 'a number'}, got {value!r}"
            return self._bounds([value])
        # arrays
        try:
            seq = list(value)
        except TypeError:
            return f"must be a list, got {value!r}"
        if self.lengths and len(seq) not in self.lengths:
            return f"must have {' or '.join(map(str, self.lengths))} elements, got {len(seq)}"
        if k == "str[]":
            bad = [v for v in seq if not isinstance(v, str)]
            return f"must be a list of strings, got {value!r}" if bad else None
        if k == "bool[]":
            return None if all(isinstance(v, bool) for v in seq) else f"must be a list of booleans, got {value!r}"
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seq):
            return f"must be a list of numbers, got {value!r}"
        return self._bounds(seq)

    def _bounds(self, seq) -> str | None:
        for i, v in enumerate(seq):
            where = f"element {i} " if self.kind.endswith("[]") else ""
            if isinstance(v, float) and not math.isfinite(v):
                return f"{where}must be finite, got {v!r}"
            if self.low is not None and v < self.low:
                return f"{where}must be >= {self.low}, got {v!r}"
            if self.high is not None and v > self.high:
                return f"{where}must be <= {self.high}, got {v!r}"
        return None


MAX_REASON_CHARS = 400


def _reason(exc: Exception, with_name: bool = True) -> str:
    """Why a set was refused, on one bounded line, for any DDS peer to read.

    The suite's typed errors (and the build functions' ValueErrors) name the
    field and the problem and never quote a file's content; anything else (a
    bug, an OSError) is named by its type only, since its text may quote what
    it read.
    """
    if isinstance(exc, DeltaError):
        text = (str(exc) if with_name else getattr(exc, "reason", None) or str(exc))
    elif isinstance(exc, (ValueError, TypeError)) and not isinstance(exc, UnicodeError):
        text = str(exc)             # the build functions' own refusals (the loaders raise typed errors)
    elif isinstance(exc, OSError):
        text = f"cannot be used: {exc.strerror or type(exc).__name__}"
    elif isinstance(exc, MemoryError):
        text = "needs more memory than there is (a smaller request)"
    else:
        text = f"cannot be used ({type(exc).__name__})"
    return _bounded(text)


def _bounded(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= MAX_REASON_CHARS else text[:MAX_REASON_CHARS - 1] + "…"


def _plain(value):
    """Parameter values as plain Python: arrays become tuples."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    return tuple(value)


class ParameterSet:
    """Declares ``params`` on ``node`` and keeps them valid.

    ``build(values)`` maps every parameter value (a dict by name) to the node's
    configuration, raising DeltaError/ValueError with a reason when the values
    do not make sense together; ``apply(config)`` installs it.  Construction
    raises ParameterError when the initial values (defaults or overrides from
    ``--ros-args -p``/``--params-file``) are refused.
    """

    def __init__(self, node, params: Sequence[Param], build: Callable[[Mapping[str, Any]], Any],
                 apply: Callable[[Any], None]):
        self._node = node
        self._specs = {p.name: p for p in params}
        self._build = build
        self._apply = apply
        self._pending = None
        values = {}
        for p in params:
            # an empty list would be typed BYTE_ARRAY by rclpy: declare the type instead
            default = p.default
            if p.kind.endswith("[]") and len(p.default) == 0:
                default = _TYPE(p.ros_type)
            try:
                node.declare_parameter(p.name, default, p.descriptor())
            except InvalidParameterTypeException as exc:
                hint = " (write it with a decimal point, e.g. 500.0)" if p.kind == "float" else ""
                raise ParameterError(p.name, f"must be of type {p.kind}{hint}: {exc}") from None
            except (InvalidParameterValueException, ParameterException) as exc:
                raise ParameterError(p.name, str(exc)) from None
            value = node.get_parameter_or(p.name).value if isinstance(default, _TYPE) else \
                node.get_parameter(p.name).value
            values[p.name] = p.default if value is None else _plain(value)
            reason = p.check(values[p.name])
            if reason:
                raise ParameterError(p.name, reason)
        try:
            config = build(dict(values))
        except Exception as exc:  # noqa: BLE001 -- any refusal (or bug) is one typed line
            if isinstance(exc, DescriptionError):     # the robot file: its message names file and field
                raise ParameterError("robot", _reason(exc)) from None
            name = (getattr(exc, "name", None) or getattr(exc, "field", None)
                    or getattr(exc, "what", None) or "parameters")
            raise ParameterError(name, _reason(exc, with_name=False)) from None
        self.values = values
        apply(config)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def __getitem__(self, name):
        return self.values[name]

    def _on_set(self, parameters) -> SetParametersResult:
        self._pending = None
        changes = {}
        for prm in parameters:
            spec = self._specs.get(prm.name)
            if spec is None:       # e.g. use_sim_time: rclpy's own
                continue
            value = _plain(prm.value)
            reason = spec.check(value)
            if reason:
                return SetParametersResult(successful=False, reason=_bounded(f"{prm.name}: {reason}"))
            changes[prm.name] = value
        if not changes:
            return SetParametersResult(successful=True)
        values = dict(self.values)
        values.update(changes)
        try:
            config = self._build(dict(values))
        except Exception as exc:  # noqa: BLE001 -- refused, and the node keeps running
            return SetParametersResult(successful=False, reason=_reason(exc))
        self._pending = (values, config)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters) -> None:
        if self._pending is None:
            return
        values, config = self._pending
        self._pending = None
        self.values = values
        self._apply(config)
        self._node.get_logger().info(
            "parameters set: " + ", ".join(f"{p.name}={_plain(p.value)!r}" for p in parameters))


def robot_param(default: str = "3rus") -> Param:
    """The ``robot`` parameter every robot-dependent node takes (core's ``--robot``)."""
    from delta_core import preset_names
    return Param("robot", default, "robot description: a preset name ("
                 + ", ".join(preset_names()) + ") or a path to a YAML description file")
