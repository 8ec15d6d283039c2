"""Parameter types of the twin's nodes (nodes/_params.py): a refused set never changes a type.

Through the nodes' own parameter services, as `ros2 param set` / `describe` / `get` call them.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.utilities import try_shutdown

from lce_car_ros.nodes.lce_engine import LceEngine

pytestmark = pytest.mark.ros


class Served:
    """A node spun in this process and a client node beside it in the same executor."""

    def __init__(self, node_class: type[Any], context: Any, **kwargs: Any) -> None:
        self.node = node_class(context=context, **kwargs)
        self.client = rclpy.create_node("param_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)

    def call(self, srv: Any, service: str, request: Any) -> Any:
        client = self.client.create_client(srv, f"/{self.node.get_name()}/{service}")
        assert client.wait_for_service(timeout_sec=20.0)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=20.0)
        assert future.done()
        return future.result()

    def set(self, name: str, value: ParameterValue) -> Any:
        return self.call(SetParameters, "set_parameters",
                         SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])).results[0]

    def describe(self, name: str) -> Any:
        return self.call(DescribeParameters, "describe_parameters",
                         DescribeParameters.Request(names=[name])).descriptors[0]

    def get(self, name: str) -> Any:
        return self.call(GetParameters, "get_parameters", GetParameters.Request(names=[name])).values[0]

    def close(self) -> None:
        self.executor.shutdown()
        self.client.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def context(ros_domain: int) -> Iterator[Any]:
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        try_shutdown(context=ctx)


@pytest.fixture
def engine(context: Any) -> Iterator[Served]:
    served = Served(LceEngine, context)
    try:
        yield served
    finally:
        served.close()


STRING = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="foo")
DOUBLE = ParameterType.PARAMETER_DOUBLE


def test_a_refused_string_leaves_the_type_double(engine: Served) -> None:
    assert engine.describe("damping").type == DOUBLE
    refused = engine.set("damping", STRING)
    assert not refused.successful
    assert refused.reason == "parameter 'damping': got 'foo'; allowed: a finite number in [0, 100]"
    described = engine.describe("damping")
    assert (described.type, described.dynamic_typing) == (DOUBLE, False)
    got = engine.get("damping")
    assert (got.type, got.double_value) == (DOUBLE, 0.01)
    # a bool and an integer array are refused the same way; an exact integer still converts
    for value in (ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True),
                  ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=[1])):
        assert not engine.set("damping", value).successful
        assert engine.describe("damping").type == DOUBLE
    assert engine.set("damping", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=1)).successful
    got = engine.get("damping")
    assert (got.type, got.double_value) == (DOUBLE, 1.0)
    assert engine.describe("damping").type == DOUBLE


def test_an_atomic_set_refused_on_its_second_parameter_changes_no_type(engine: Served) -> None:
    # rclpy applies the descriptors one by one: with dynamic typing the first one's type was
    # stored before the second one's range check refused the whole set
    request = SetParametersAtomically.Request(parameters=[
        ParameterMsg(name="damping", value=STRING),
        ParameterMsg(name="gravity", value=ParameterValue(type=DOUBLE, double_value=1e9)),
    ])
    assert not engine.call(SetParametersAtomically, "set_parameters_atomically", request).result.successful
    assert not engine.node.set_parameters_atomically(
        [rclpy.parameter.Parameter("damping", value="bar"), rclpy.parameter.Parameter("gravity", value=1e9)],
    ).successful
    assert engine.describe("damping").type == DOUBLE
    assert engine.describe("gravity").type == DOUBLE
    assert engine.get("damping").double_value == 0.01


def test_an_integer_from_a_parameter_file_is_declared_as_the_schemas_double(context: Any) -> None:
    served = Served(LceEngine, context, parameter_overrides=[rclpy.parameter.Parameter("gravity", value=9)])
    try:
        got = served.get("gravity")
        assert (got.type, got.double_value) == (DOUBLE, 9.0)
        assert served.describe("gravity").type == DOUBLE
        assert served.node.known["gravity"] == 9.0
    finally:
        served.close()
