"""ParameterSet on a real node, driven over DDS through the parameter services."""
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from delta_ros.params import Param, ParameterError, ParameterSet, robot_param


class _Node(Node):
    def __init__(self, **kw):
        super().__init__("param_probe", **kw)
        self.applied = []

        def build(v):
            if v["low_m"] >= v["high_m"]:
                raise ValueError(f"low_m ({v['low_m']}) must be below high_m ({v['high_m']})")
            from delta_core import load_robot
            return (load_robot(v["robot"]).name, v["rate_hz"], v["mode"], v["gains"])

        self.params = ParameterSet(self, [
            robot_param(),
            Param("rate_hz", 1000.0, "control rate", low=1.0, high=5000.0),
            Param("mode", "wall", "clock mode", choices=("wall", "sim")),
            Param("gains", (1.0, 2.0, 3.0), "diagonal gains", low=0.0, lengths=(3,)),
            Param("low_m", 0.0, "lower bound"),
            Param("high_m", 1.0, "upper bound"),
            Param("steps", 5, "an integer", low=1, high=10),
        ], build, self.applied.append)


def _set(spinner, client, params):
    fut = client.set_parameters(params)
    spinner.until(fut.done, 5.0, "set_parameters")
    return fut.result().results


def test_parameters_are_declared_with_descriptions_and_ranges(spinner, ros_context):
    node = spinner.add(_Node(context=ros_context))
    probe = spinner.add(rclpy.create_node("probe", context=ros_context))
    client = AsyncParameterClient(probe, "param_probe")
    spinner.until(lambda: client.services_are_ready(), 5.0, "parameter services")
    fut = client.describe_parameters(["rate_hz", "gains", "mode", "steps", "robot"])
    spinner.until(fut.done, 5.0, "describe")
    d = {x.name: x for x in fut.result().descriptors}
    assert d["rate_hz"].description == "control rate"
    assert d["rate_hz"].floating_point_range[0].from_value == 1.0
    assert d["rate_hz"].floating_point_range[0].to_value == 5000.0
    assert d["steps"].integer_range[0].to_value == 10
    assert "wall" in d["mode"].additional_constraints
    assert "length 3" in d["gains"].additional_constraints
    assert "3rus" in d["robot"].description
    assert node.applied == [("3rus", 1000.0, "wall", (1.0, 2.0, 3.0))]


@pytest.mark.parametrize("param, fragment", [
    (Parameter("rate_hz", value=9000.0), "5000"),                       # range (rclpy)
    (Parameter("mode", value="fast"), "must be one of wall, sim"),      # choices
    (Parameter("gains", value=[1.0, 2.0]), "must have 3 elements"),      # length
    (Parameter("gains", value=[1.0, -2.0, 3.0]), "element 1 must be >= 0"),
    (Parameter("gains", value=[1.0, float("nan"), 3.0]), "must be finite"),
    (Parameter("low_m", value=2.0), "must be below high_m"),             # cross-check by build
    (Parameter("robot", value="no-such-robot"), "neither a preset"),     # core's own error
    (Parameter("steps", value=11), "10"),
])
def test_invalid_values_are_refused_with_a_reason_and_the_old_value_kept(spinner, ros_context,
                                                                         param, fragment):
    node = spinner.add(_Node(context=ros_context))
    probe = spinner.add(rclpy.create_node("probe", context=ros_context))
    client = AsyncParameterClient(probe, "param_probe")
    spinner.until(lambda: client.services_are_ready(), 5.0, "parameter services")
    before = node.get_parameter(param.name).value
    (res,) = _set(spinner, client, [param])
    assert not res.successful
    assert fragment in res.reason
    assert node.get_parameter(param.name).value == before
    assert len(node.applied) == 1          # nothing new was applied


def test_a_valid_set_is_applied_once_with_all_values(spinner, ros_context):
    node = spinner.add(_Node(context=ros_context))
    probe = spinner.add(rclpy.create_node("probe", context=ros_context))
    client = AsyncParameterClient(probe, "param_probe")
    spinner.until(lambda: client.services_are_ready(), 5.0, "parameter services")
    res = _set(spinner, client, [Parameter("mode", value="sim"), Parameter("robot", value="3pus")])
    assert all(r.successful for r in res)
    assert node.applied[-1] == ("3pus", 1000.0, "sim", (1.0, 2.0, 3.0))
    assert node.params["mode"] == "sim"


@pytest.mark.parametrize("override, fragment", [
    (Parameter("rate_hz", value=500), "decimal point"),        # int given for a double
    (Parameter("rate_hz", value=0.5), "out of range"),
    (Parameter("mode", value="x"), "must be one of"),
    (Parameter("low_m", value=5.0), "must be below"),
])
def test_bad_start_up_overrides_raise_a_parameter_error(ros_context, override, fragment):
    with pytest.raises(ParameterError, match=fragment):
        _Node(context=ros_context, parameter_overrides=[override])
