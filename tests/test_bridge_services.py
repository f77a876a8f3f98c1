"""The graph's services from a Foxglove client (the *Services* capability): advertised
with their ros2msg request and response definitions, called in CDR through the bridge,
and a bad request failed with its reason."""

import threading
import time

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message

from aeropend_msgs_util.nodes.bridge_node import BridgeNode
from aeropend_msgs_util.nodes.foxglove_services import service_definitions

from foxglove_client import Client

NS = '/svc'


def test_service_definitions_are_the_srv_halves_with_their_dependencies():
    request, response = service_definitions('rcl_interfaces/srv/SetParameters')
    assert (
        request.startswith('# A list of parameters to set.') or 'Parameter[] parameters' in request
    )
    assert (
        'MSG: rcl_interfaces/Parameter' in request
        and 'MSG: rcl_interfaces/ParameterValue' in request
    )
    assert request.count('MSG: rcl_interfaces/ParameterValue') == 1
    assert 'SetParametersResult[] results' in response and '---' not in response.split('MSG:')[0]


def test_a_client_calls_a_nodes_service_through_the_bridge(ros_domain):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node('gains', namespace=NS, context=ctx)
    node.declare_parameter('k', 2.5)
    bridge = BridgeNode(
        context=ctx, namespace=NS, parameter_overrides=[rclpy.parameter.Parameter('port', value=0)]
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(bridge)
    threading.Thread(target=ex.spin, daemon=True).start()
    client = None
    try:
        client = Client(bridge.url)
        get, set_ = f'{NS}/gains/get_parameters', f'{NS}/gains/set_parameters'
        assert client.wait(lambda s: {get, set_} <= set(s.services), 30), client.session.services
        assert 'services' in client.session.server_info['capabilities']
        advertised = client.session.services[get]
        assert advertised['type'] == 'rcl_interfaces/srv/GetParameters'
        assert advertised['request']['schemaName'] == 'rcl_interfaces/srv/GetParameters_Request'
        assert advertised['response']['schemaEncoding'] == 'ros2msg'

        client.call_service(get, 1, serialize_message(GetParameters.Request(names=['k'])))
        assert client.wait(lambda s: 1 in s.service_responses, 30), client.session.service_failures
        got = deserialize_message(client.session.service_responses[1], GetParameters.Response)
        assert got.values[0].double_value == 2.5

        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=4.0)
        request = SetParameters.Request(parameters=[ParameterMsg(name='k', value=value)])
        client.call_service(set_, 2, serialize_message(request))
        assert client.wait(lambda s: 2 in s.service_responses, 30)
        result = deserialize_message(client.session.service_responses[2], SetParameters.Response)
        assert result.results[0].successful
        deadline = time.monotonic() + 10
        while node.get_parameter('k').value != 4.0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.get_parameter('k').value == 4.0

        client.call_service(get, 3, b'\x00\x01')  # not a request in CDR
        assert client.wait(lambda s: 3 in s.service_failures, 30)
        assert 'not a GetParameters request' in client.session.service_failures[3]
    finally:
        if client is not None:
            client.close()
        ex.shutdown()
        bridge.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
