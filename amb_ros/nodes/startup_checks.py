"""
Start-up checks of a node's parameters, and the one line that says what is wrong.

Before rcl reads them: the ``--params-file`` files and ``-p`` values (a file that cannot be
parsed, a value that is not YAML). Once the node is built: override names it does not declare,
a bare ``-p`` that the node's own params file section overrides (ROS applies the section), an
integer for a double (``coerce_overrides`` at start-up, ``int_for_double`` at runtime). Every
refusal is worded ``parameter <name>: <reason>`` (``start_error``) for the line
``<node>: error: ...`` and exit 2.
"""

import difflib
import sys
from pathlib import Path

from rclpy.parameter import Parameter
import yaml

from ..core.params import ParameterError
from ..core.scenario import SHARED, parse_params_file, section_matches
from .parameters import RCL_RULE, named, parameter_message, shorten


def params_files(args):
    """``--params-file`` paths of a command line (``args``, else ``sys.argv``)."""
    argv = list(sys.argv[1:] if args is None else args)
    return [argv[k + 1] for k, a in enumerate(argv[:-1]) if a == '--params-file']


class ParamsFileError(ParameterError):
    """A params file that cannot be read or parsed (its line names the file, not a parameter)."""


def check_params_files(args):
    """
    Refuse a params file or a ``-p`` value that cannot be parsed, before rcl does it.

    Raises ParamsFileError for a file, a named ParameterError for a ``-p`` value.
    """
    for path in params_files(args):
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as err:
            raise ParamsFileError(f'params file {path}: cannot read it ({err})') from None
        try:
            parse_params_file(text, path)
        except ParameterError as err:
            raise ParamsFileError(str(err)) from None
    for name, rule in _command_params(args, bare=False):
        try:
            yaml.safe_load(rule.split(':=', 1)[1])
        except (yaml.YAMLError, RecursionError):  # rcl would refuse it too (its own line first)
            raise named(name, f'cannot parse -p {rule} (the value is YAML: a number, '
                        'true/false, a string or a list [a, b])') from None


def check_overrides(node, args=None):
    """
    Refuse parameter overrides the node does not declare (but the shared ``/**`` keys).

    Also refuse a bare ``-p name:=value`` that a params file's own section for this node
    overrides (``shadowed_overrides``): ROS applies the node's section over it, silently.
    """
    declared = node._parameters
    unknown = sorted(name for name in node._parameter_overrides
                     if name not in declared and name.split('.')[0] not in SHARED
                     and not name.startswith('qos_overrides.'))
    if unknown:
        name = unknown[0]
        close = difflib.get_close_matches(name, sorted(declared), n=3)
        hint = f'; did you mean {" or ".join(close)}?' if close else (
            f'; valid: {", ".join(sorted(declared))}')
        more = f' (also unknown: {", ".join(unknown[1:])})' if unknown[1:] else ''
        raise named(name, f'not a parameter of node {node.get_name()}{more}{hint}')
    shadowed_overrides(node, args)


def _command_params(args, bare=True):
    """
    List the ``-p name:=value`` rules of a command line as ``(name, rule)``, in order.

    ``bare``: only those without a ``node:`` prefix (wildcard assignments).
    """
    argv = list(sys.argv[1:] if args is None else args)
    rules, ros = [], False
    for k, word in enumerate(argv):
        if word == '--ros-args':
            ros = True
        elif word == '--':
            ros = False
        elif ros and word in ('-p', '--param') and k + 1 < len(argv):
            rule = argv[k + 1]
            name = rule.split(':=', 1)[0]
            if ':=' in rule and not (bare and ':' in name):
                rules.append((name.split(':')[-1], rule))
    return rules


def _leaves(tree, prefix=''):
    """Dotted parameter names of a ``ros__parameters`` tree (as rcl flattens it)."""
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _leaves(value, f'{prefix}{key}.')
        else:
            yield f'{prefix}{key}'


def shadowed_overrides(node, args=None):
    """
    Refuse a bare ``-p`` that a params file's section for this very node overrides.

    rcl gives a section naming the node (``/**/controller``, ``controller``) precedence over a
    wildcard one, and a bare ``-p`` is a wildcard (``/**``) assignment, whatever its place on
    the command line (ros2/rclcpp#953): ``--params-file beam_pid.yaml -p pid.omega:=-5.0``
    would run with the file's value without a word. The node says so instead, and how to
    write it (``-p controller:pid.omega:=...`` names the node, and wins).
    """
    rules = _command_params(args)
    if not rules:
        return
    fqn = node.get_fully_qualified_name()
    for path in params_files(args):
        try:
            sections = parse_params_file(Path(path).read_text(), path)
        except (OSError, UnicodeDecodeError):
            continue  # check_params_files has refused it already
        for key, section in sections.items():
            if key == '/**' or not section_matches(key, fqn):
                continue
            leaves = set(_leaves(section.get('ros__parameters') or {}))
            for name, rule in rules:
                if name in leaves:
                    raise named(name, f'-p {rule} is overridden by section {key} of {path} '
                                '(ROS applies a node\'s own section over a bare -p); write '
                                f'-p {node.get_name()}:{rule}, or change the file')


# -- an integer for a double ------------------------------------------------------------------
def _as_double(param, declared):
    """``param`` as the double (array) it stands for when ``declared`` is a double type."""
    t = Parameter.Type
    if declared == t.DOUBLE and param.type_ == t.INTEGER:
        return Parameter(param.name, t.DOUBLE, float(param.value))
    if declared == t.DOUBLE_ARRAY and param.type_ == t.INTEGER_ARRAY:
        return Parameter(param.name, t.DOUBLE_ARRAY, [float(v) for v in param.value])
    return param


def coerce_overrides(node, namespace, parameters):
    """
    Take an integer override (``-p pid.omega:=120``) of a double parameter as the double.

    Call it from ``declare_parameters`` before rclpy's: rclpy would refuse the override by type
    (InvalidParameterTypeException) where ``ros2 param set`` users and ``amb sim`` write 120
    for 120.0. Arguments as ``rclpy.node.Node.declare_parameters``.
    """
    overrides = node._parameter_overrides
    for item in parameters:
        name = f'{namespace}.{item[0]}' if namespace else item[0]
        if name not in overrides or len(item) < 2:
            continue
        second = item[1]
        desc = item[2] if len(item) > 2 else None
        if isinstance(second, Parameter.Type):
            declared = second
        elif desc is not None and desc.dynamic_typing:
            continue
        else:
            try:
                declared = Parameter.Type.from_parameter_value(second)
            except TypeError:
                continue
        overrides[name] = _as_double(overrides[name], declared)


def int_for_double(node):
    """
    Return a pre-set parameters callback that turns an integer for a double into the double.

    rclpy checks a runtime set against the declared type before any on-set callback; a pre-set
    callback (``Node.add_pre_set_parameters_callback``) may rewrite the list first, so
    ``ros2 param set /controller pid.omega 120`` sets 120.0.

    It also logs at warn (at most one a second, shortened) the sets that rclpy itself will
    refuse before any on-set callback sees them: an undeclared name, a read-only parameter, a
    wrong type, a value outside the descriptor's range.
    """
    def pre_set(params):
        out = []
        for p in params:
            desc = node._descriptors.get(p.name)
            if desc is not None and not desc.dynamic_typing:
                p = _as_double(p, Parameter.Type(desc.type))
            out.append(p)
            if desc is None:
                reason = 'not declared'
            else:
                result = node._apply_descriptor(p, None, True)
                reason = None if result.successful else result.reason
            if reason:
                node.get_logger().warn(f'parameter {shorten(p.name)} refused: '
                                       f'{shorten(reason)}', throttle_duration_sec=1.0)
        return out
    return pre_set


# -- the one line of a refused start ----------------------------------------------------------
def start_error(err, node=None):
    """
    Word the line of a refused start: ``parameter <name>: <reason>`` (no ``<node>:``).

    Parameters
    ----------
    err : Exception
        ParameterError, rclpy's ParameterException or ValueError raised while the node started,
        or the RuntimeError of ``rclpy.init`` refusing the command line.
    node : rclpy.node.Node, optional
        The node (even half-built), whose parameter names and overrides help to name it.

    """
    names, preferred = (), ()
    if node is not None:
        names = set(getattr(node, '_parameters', {})) | set(
            getattr(node, '_parameter_overrides', {}))
        preferred = getattr(node, '_parameter_overrides', {})
    if isinstance(err, ParamsFileError):
        return ' '.join(str(err).split())
    rule = RCL_RULE.search(str(err))
    if rule:  # rcl could not parse a -p value
        name = rule['rule'].split(':=', 1)[0].split(':')[-1]
        return (f'parameter {name}: cannot parse -p {rule["rule"]} (the value is YAML: a '
                'number, true/false, a string or a list [a, b])')
    if isinstance(err, RuntimeError):  # rcl refused the command line otherwise
        return str(err).strip().splitlines()[0]
    return parameter_message(str(err), names, preferred)
