"""
``amb param list|get|set|describe|dump|load NODE [NAME|FILE] [VALUE]``: ros2 param without ros2cli.

It talks to the standard parameter services of a running node through rclpy's
``AsyncParameterClient``, with the value syntax and the output of ``ros2 param``.
"""

import re
import sys

import rclpy
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rclpy.parameter_client import AsyncParameterClient

from ..core.scenario import parse_value

_FIELDS = {ParameterType.PARAMETER_BOOL: ('bool_value', 'Boolean', 'boolean'),
           ParameterType.PARAMETER_INTEGER: ('integer_value', 'Integer', 'integer'),
           ParameterType.PARAMETER_DOUBLE: ('double_value', 'Double', 'double'),
           ParameterType.PARAMETER_STRING: ('string_value', 'String', 'string'),
           ParameterType.PARAMETER_BYTE_ARRAY: ('byte_array_value', 'Byte array', 'byte array'),
           ParameterType.PARAMETER_BOOL_ARRAY: ('bool_array_value', 'Boolean array',
                                                'boolean array'),
           ParameterType.PARAMETER_INTEGER_ARRAY: ('integer_array_value', 'Integer array',
                                                   'integer array'),
           ParameterType.PARAMETER_DOUBLE_ARRAY: ('double_array_value', 'Double array',
                                                  'double array'),
           ParameterType.PARAMETER_STRING_ARRAY: ('string_array_value', 'String array',
                                                  'string array')}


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


def file_parameters(path, node):
    """
    Parameters a params file gives ``node``, as ``ros2 param load`` applies them.

    The sections that match the node's full name (``/**``, ``/**/plant``, ``plant``,
    ``/rig1/plant``, ...) are merged in file order, the more specific after ``/**``; nested
    names are joined with dots.

    Parameters
    ----------
    path : str
        ROS 2 params file.
    node : str
        Full node name, e.g. ``/rig1/plant``.

    Returns
    -------
    dict of str to object

    Raises
    ------
    ValueError
        The file cannot be read or is not a params file.

    """
    try:
        with open(path) as stream:
            data = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f'cannot read {path}: {str(err).splitlines()[0]}') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path} is not a ROS 2 params file')
    params = {}
    for key in sorted(data, key=lambda k: k != '/**'):
        section = data[key]
        if not section_matches(str(key), node):
            continue
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'),
                                                           dict):
            raise ValueError(f'{path}: section {key} has no ros__parameters')
        _flatten(section['ros__parameters'], '', params)
    return params


def section_matches(key, node):
    """
    Tell whether a params-file section ``key`` applies to the node named ``node``.

    The rules of rcl's params-file parser: a key is a full node name (a leading ``/`` is
    implied), ``*`` stands for one name token and ``/**`` for any number of namespace levels,
    so ``/**`` applies to every node and ``/**/plant`` to ``plant`` in any namespace.
    """
    pattern = ''
    for token in key.strip('/').split('/'):
        if token == '**':
            pattern += '(/[^/]+)*'
        elif token == '*':
            pattern += '/[^/]+'
        else:
            pattern += '/' + re.escape(token).replace(r'\*', '[^/]*')
    return re.fullmatch(pattern, node) is not None


def _flatten(tree, prefix, out):
    for name, value in tree.items():
        if isinstance(value, dict):
            _flatten(value, f'{prefix}{name}.', out)
        else:
            out[f'{prefix}{name}'] = value


class ParamClient:
    """One node's parameter services, over rclpy's ``AsyncParameterClient``."""

    def __init__(self, node_name, timeout=5.0):
        rclpy.init()
        self.node = rclpy.create_node('amb_param_client')
        self.target = node_name if node_name.startswith('/') else '/' + node_name
        self.timeout = timeout
        self.client = AsyncParameterClient(self.node, self.target)
        if not self.client.wait_for_services(timeout_sec=timeout):
            raise TimeoutError(f'node {self.target} not found (no parameter services)')

    def _wait(self, future, what):
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=self.timeout)
        if not future.done():
            raise TimeoutError(f'{self.target}/{what} did not answer')
        return future.result()

    def names(self):
        """Return every parameter name of the node, sorted."""
        return sorted(self._wait(self.client.list_parameters(), 'list_parameters').result.names)

    def get(self, names):
        """Return the ``ParameterValue`` of each name (NOT_SET for unknown names)."""
        values = list(self._wait(self.client.get_parameters(names), 'get_parameters').values)
        return values + [ParameterValue()] * (len(names) - len(values))

    def describe(self, names):
        """Return the ``ParameterDescriptor`` of each name."""
        return self._wait(self.client.describe_parameters(names),
                          'describe_parameters').descriptors

    def set(self, values):
        """Set ``{name: value}``; return the ``SetParametersResult`` of each, in order."""
        msgs = [ParameterMsg(name=name, value=to_value(value)) for name, value in values.items()]
        return self._wait(self.client.set_parameters(msgs), 'set_parameters').results

    def close(self):
        """Leave the graph."""
        self.node.destroy_node()
        rclpy.try_shutdown()


def _describe(descriptor):
    lines = [f'Parameter name: {descriptor.name}',
             f'  Type: {_FIELDS.get(descriptor.type, (None, None, "not set"))[2]}']
    if descriptor.description:
        lines.append(f'  Description: {descriptor.description}')
    constraints = []
    for ranges in (descriptor.floating_point_range, descriptor.integer_range):
        for r in ranges:
            constraints += [f'    Min value: {r.from_value}', f'    Max value: {r.to_value}']
            if r.step:
                constraints.append(f'    Step: {r.step}')
    if descriptor.read_only:
        constraints.append('    Read only: true')
    if descriptor.additional_constraints:
        constraints.append(f'    {descriptor.additional_constraints}')
    if constraints:
        lines += ['  Constraints:'] + constraints
    return '\n'.join(lines)


def _dump(client):
    names = client.names()
    params = {}
    for name, value in zip(names, client.get(names)):  # nest dotted names as ros2 param dump
        *groups, leaf = name.split('.')
        target = params
        for group in groups:
            target = target.setdefault(group, {})
        target[leaf] = from_value(value)
    return yaml.safe_dump({client.target: {'ros__parameters': params}}, default_flow_style=None)


def _run(client, args):
    if args.verb == 'list':
        print(f'{client.target}:')
        for name in client.names():
            print(f'  {name}')
    elif args.verb == 'get':
        (value,) = client.get([args.name])
        if value.type == ParameterType.PARAMETER_NOT_SET:
            print('Parameter not set.')
            return 1
        print(f'{_FIELDS[value.type][1]} value is: {from_value(value)}')
    elif args.verb == 'describe':
        for descriptor in client.describe([args.name, *args.value]):
            print(_describe(descriptor))
    elif args.verb == 'set':
        (result,) = client.set({args.name: parse_value(args.value[0])})
        if not result.successful:
            print(f'Setting parameter failed: {result.reason}')
            return 1
        print('Set parameter successful')
    elif args.verb == 'load':
        values = file_parameters(args.name, client.target)
        failed = 0
        for name, result in zip(values, client.set(values)):
            if result.successful:
                print(f'Set parameter {name} successful')
            else:
                failed += 1
                print(f'Set parameter {name} failed: {result.reason}')
        return 1 if failed else 0
    else:
        print(_dump(client), end='')
    return 0


def main(args):
    """Run one ``amb param`` verb; return the exit code."""
    needs = {'get': ('name',), 'describe': ('name',), 'set': ('name', 'value'),
             'load': ('name',)}.get(args.verb, ())
    missing = [n if n != 'name' or args.verb != 'load' else 'file' for n in needs
               if getattr(args, n) in (None, [])]
    if missing:
        print(f'amb param: error: {args.verb} needs {" and ".join(missing)}', file=sys.stderr)
        return 2
    extra = {'set': args.value[1:], 'describe': []}.get(args.verb, args.value)
    if extra:  # describe takes several names, set one value, the others no more words
        print(f'amb param: error: {args.verb} takes no further word: {" ".join(extra)}',
              file=sys.stderr)
        return 2
    try:
        client = ParamClient(args.node, args.timeout)
    except TimeoutError as err:
        rclpy.try_shutdown()
        print(f'amb param: error: {err}', file=sys.stderr)
        return 2
    except Exception as err:  # rclpy init failures are environment problems
        print(f'amb param: error: {err}', file=sys.stderr)
        return 2
    try:
        return _run(client, args)
    except (TimeoutError, ValueError) as err:
        print(f'amb param: error: {err}', file=sys.stderr)
        return 2
    finally:
        client.close()
