"""
``amb param list|get|set|dump NODE [NAME] [VALUE]``: ``ros2 param`` without ros2cli.

It talks to the standard parameter services of a running node, with the same value syntax
and output.
"""

import sys

import rclpy
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

from ..core.scenario import parse_value

_FIELDS = {ParameterType.PARAMETER_BOOL: ('bool_value', 'Boolean'),
           ParameterType.PARAMETER_INTEGER: ('integer_value', 'Integer'),
           ParameterType.PARAMETER_DOUBLE: ('double_value', 'Double'),
           ParameterType.PARAMETER_STRING: ('string_value', 'String'),
           ParameterType.PARAMETER_BYTE_ARRAY: ('byte_array_value', 'Byte array'),
           ParameterType.PARAMETER_BOOL_ARRAY: ('bool_array_value', 'Boolean array'),
           ParameterType.PARAMETER_INTEGER_ARRAY: ('integer_array_value', 'Integer array'),
           ParameterType.PARAMETER_DOUBLE_ARRAY: ('double_array_value', 'Double array'),
           ParameterType.PARAMETER_STRING_ARRAY: ('string_array_value', 'String array')}


def to_value(value):
    """Python value -> ``ParameterValue`` (the typing of ``ros2 param set``)."""
    msg = ParameterValue()
    if isinstance(value, bool):
        msg.type, msg.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        msg.type, msg.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        msg.type, msg.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        msg.type, msg.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, list):
        kinds = {type(v) for v in value}
        if kinds <= {float, int} and float in kinds:
            msg.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            msg.double_array_value = [float(v) for v in value]
        elif kinds == {int}:
            msg.type, msg.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, value
        elif kinds == {bool}:
            msg.type, msg.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, value
        else:
            msg.type = ParameterType.PARAMETER_STRING_ARRAY
            msg.string_array_value = [str(v) for v in value]
    return msg


def from_value(msg):
    """``ParameterValue`` -> Python value (None when not set)."""
    field = _FIELDS.get(msg.type)
    if field is None:
        return None
    value = getattr(msg, field[0])
    return list(value) if not isinstance(value, (bool, int, float, str)) else value


class ParamClient:
    """Service clients of one node's parameters."""

    def __init__(self, node_name, timeout=5.0):
        rclpy.init()
        self.node = rclpy.create_node('amb_param_client')
        self.target = node_name if node_name.startswith('/') else '/' + node_name
        self.timeout = timeout

    def call(self, srv, name, request):
        client = self.node.create_client(srv, f'{self.target}/{name}')
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TimeoutError(f'node {self.target} not found (no {name} service)')
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=self.timeout)
        if not future.done():
            raise TimeoutError(f'{self.target}/{name} did not answer')
        return future.result()

    def names(self):
        return sorted(self.call(ListParameters, 'list_parameters',
                                ListParameters.Request()).result.names)

    def get(self, names):
        response = self.call(GetParameters, 'get_parameters', GetParameters.Request(names=names))
        return response.values

    def set(self, name, value):
        request = SetParameters.Request(parameters=[ParameterMsg(name=name,
                                                                 value=to_value(value))])
        return self.call(SetParameters, 'set_parameters', request).results[0]

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown()


def main(args):
    """Run one ``amb param`` verb; return the exit code."""
    try:
        client = ParamClient(args.node, args.timeout)
    except Exception as err:  # rclpy init failures are environment problems
        print(f'amb param: error: {err}', file=sys.stderr)
        return 2
    try:
        if args.verb == 'list':
            print(f'{client.target}:')
            for name in client.names():
                print(f'  {name}')
        elif args.verb == 'get':
            if not args.name:
                raise ValueError('get needs a parameter name')
            (value,) = client.get([args.name])
            if value.type == ParameterType.PARAMETER_NOT_SET:
                print('Parameter not set.')
                return 1
            print(f'{_FIELDS[value.type][1]} value is: {from_value(value)}')
        elif args.verb == 'set':
            if not args.name or args.value is None:
                raise ValueError('set needs a parameter name and a value')
            result = client.set(args.name, parse_value(args.value))
            if not result.successful:
                print(f'Setting parameter failed: {result.reason}')
                return 1
            print('Set parameter successful')
        else:
            names = client.names()
            values = client.get(names)
            params = {}
            for name, value in zip(names, values):  # nest dotted names as ros2 param dump
                *groups, leaf = name.split('.')
                target = params
                for group in groups:
                    target = target.setdefault(group, {})
                target[leaf] = from_value(value)
            print(yaml.safe_dump({client.target: {'ros__parameters': params}},
                                 default_flow_style=None), end='')
    except (TimeoutError, ValueError) as err:
        print(f'amb param: error: {err}', file=sys.stderr)
        return 2
    finally:
        client.close()
    return 0
