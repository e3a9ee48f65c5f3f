"""
ROS parameters of the nodes: declared from the core's dataclasses, validated, staged.

Start values are checked before the node runs: one line ``<node>: error: parameter <name>:
<reason>`` and exit 2 (``start_error``). A runtime set is prepared and refused with the reason
(logged at warn, throttled), or committed by the core at its next sample (logged at info). An
integer given for a double parameter is taken as that double, at start-up (``coerce_overrides``)
and at runtime (``int_for_double``), as ``ros2 param set`` users and ``amb sim`` expect.
"""

import difflib
import re
import sys
from pathlib import Path

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter
import yaml

from ..core.params import TIMINGS, ParameterError, lookup
from ..core.plants import PLANTS, make_plant
from ..core.scenario import (NODE_PARAMS, SHARED, RosParams, parse_params_file,
                             section_matches)

#: Longest text of a refused runtime value in a log line (it may come from anyone on the domain).
VALUE_CHARS = 160


def named(name, reason):
    """Return a ParameterError that names its parameter: ``parameter <name>: <reason>``."""
    return ParameterError(f'parameter {name}: {reason}')


def _named_from(err, names, prefix=''):
    """Re-raise a core ParameterError (``field: reason``) under the full parameter name."""
    return ParameterError(parameter_message(str(err), [prefix + n for n in names],
                                            prefix=prefix))


_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def descriptor(name, default, meta):
    """
    ROS parameter descriptor of one dataclass field (unit in the description, range, type).

    Parameters
    ----------
    name : str
        Parameter name.
    default : object
        Field default (its type sets the parameter type).
    meta : dict
        Field metadata from ``Params.specs``.

    """
    text = meta.get('description', '')
    if meta.get('unit'):
        text += f' [{meta["unit"]}]'
    if meta.get('choices'):
        text += f' (one of: {", ".join(meta["choices"])})'
    desc = ParameterDescriptor(name=name, description=text,
                               read_only=bool(meta.get('read_only')))
    if isinstance(default, tuple):
        desc.type = (ParameterType.PARAMETER_STRING_ARRAY if meta.get('items') is str
                     else ParameterType.PARAMETER_DOUBLE_ARRAY)
    else:
        desc.type = _TYPES[type(default)]
    low, high = meta.get('low'), meta.get('high')
    if low is not None and high is not None and not isinstance(default, (tuple, bool)):
        if isinstance(default, int):
            desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        elif isinstance(default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                            to_value=float(high), step=0.0)]
    return desc


def declare_params(node, cls, prefix='', read_only=False, writable=()):
    """
    Declare every field of a Params class as a ROS parameter; return the values as a dict.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    cls : type
        A ``Params`` subclass.
    prefix : str
        Name prefix (``'rig.'``, ``'pid.'``).
    read_only : bool
        Force every field read-only (structural groups such as the rig) ...
    writable : sequence of str
        ... except these (the rotor speed of the rig).

    """
    values = {}
    for name, default, meta in cls.specs():
        if read_only and name not in writable:
            meta = dict(meta, read_only=True)
        desc = descriptor(prefix + name, default, meta)
        if isinstance(default, tuple) and not default:
            # rclpy infers BYTE_ARRAY from an empty list: declare by type, then set [].
            kind = (Parameter.Type.STRING_ARRAY if meta.get('items') is str
                    else Parameter.Type.DOUBLE_ARRAY)
            node.declare_parameter(prefix + name, kind, desc)
            try:
                value = node.get_parameter(prefix + name).value
            except ParameterUninitializedException:
                node.set_parameters([Parameter(prefix + name, kind, [])])
                value = []
            values[name] = list(value)
            continue
        value = list(default) if isinstance(default, tuple) else default
        param = node.declare_parameter(prefix + name, value, desc)
        values[name] = list(param.value) if isinstance(default, tuple) else param.value
    try:
        cls.from_dict(values)
    except ParameterError as err:  # the core says 'omega: ...'; the node says 'pid.omega'
        raise _named_from(err, values, prefix) from None
    return values


def declare_structural(node, with_timing=True, clock_source=False):
    """
    Declare ``model``, ``rate_hz`` (and ``timing``) read-only; return their values.

    ``clock_source``: the node publishes the rig's ``/clock`` in lockstep (the plant), so it
    cannot follow one (``use_sim_time`` would wait on its own timers for ever).
    """
    model = node.declare_parameter('model', 'beam', ParameterDescriptor(
        description='rig model (beam, disk, shaft, zero_bias, ball)', read_only=True)).value
    rate = node.declare_parameter('rate_hz', 10000.0, ParameterDescriptor(
        description='control rate [Hz]', read_only=True,
        floating_point_range=[FloatingPointRange(from_value=1.0, to_value=1e6)])).value
    timing = 'lockstep'
    if with_timing:
        timing = node.declare_parameter('timing', 'lockstep', ParameterDescriptor(
            description='timing mode (realtime or lockstep)', read_only=True)).value
        if timing not in TIMINGS:
            raise named('timing', f'{timing!r} is not one of {", ".join(TIMINGS)}')
        if timing == 'realtime' and node.get_parameter('use_sim_time').value:
            raise named('use_sim_time', 'true needs the /clock of a lockstep plant; a realtime '
                        'node runs on wall time')
        if clock_source and node.get_parameter('use_sim_time').value:
            raise named('use_sim_time', 'the lockstep plant publishes /clock itself and cannot '
                        'follow it; leave use_sim_time false')
    return model, float(rate), timing


def declare_rig(node, model, options=None):
    """
    Check the model name and declare its rig constants (``rig.*``, read-only but the speed).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    model : str
        Rig name (raises ParameterError listing the valid ones).
    options : PlantParams, optional
        Realism options of the plant node.

    Returns
    -------
    Plant
        The node's model of the rig.

    """
    try:
        cls = lookup(PLANTS, model, 'plant model')
    except ParameterError as err:
        raise named('model', err) from None
    rig = declare_params(node, cls.Rig, 'rig.', read_only=True, writable=('rotor_speed',))
    try:
        return make_plant(model, rig, options)
    except ParameterError as err:
        raise ParameterError(parameter_message(str(err), node._parameters,
                                               node._parameter_overrides)) from None


def group_changes(params, prefix):
    """Split ``rclpy.Parameter`` changes of ``prefix.name`` into a plain dict."""
    return {p.name[len(prefix):]: _plain(p.value) for p in params if p.name.startswith(prefix)}


def node_params(node):
    """
    Validate the node's own parameters (``scenario.NODE_PARAMS``, keyed by the node's name).

    Returns
    -------
    Params
        ``PlantNodeParams`` of the plant, ``RosParams`` of the others (raises ParameterError).

    """
    cls = NODE_PARAMS.get(node.get_name(), RosParams)
    values = {name: _plain(node.get_parameter(name).value)
              for name, _, _ in cls.specs() if node.has_parameter(name)}
    try:
        return cls.from_dict(values)
    except ParameterError as err:
        raise _named_from(err, values) from None


def check_node_only(node, current, changes):
    """
    Validate the node-only part of a runtime parameter set against the running node.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    current : Params
        Its node-only parameters now (``node_params``).
    changes : dict
        The whole set (name -> value); only the node-only names are looked at.

    Returns
    -------
    Params
        The node-only parameters after the set (raises ParameterError with the reason).

    """
    own = {name: changes[name] for name, _, _ in current.specs() if name in changes}
    if 'use_sim_time' in own:
        raise ParameterError('use_sim_time follows the timing mode; it cannot change while '
                             'the node runs')
    if not own:
        return current
    new = current.replace(**own)
    current.check_tightening(new)
    return new


def stage_changes(node, prepare, commit):
    """
    Map a node's parameter sets onto a core's prepare and commit.

    The on-set callback calls ``prepare(changes)`` (a dict of the changed names; it returns the
    prepared change or raises ParameterError with the reason, which refuses the set); the
    post-set callback, which rclpy calls only once the set has succeeded, passes that change to
    ``commit`` (the pre/on/post split of ros2/demos ``set_parameters_callback.py``). The core
    applies a committed change at the top of its next sample. The node's own parameters
    (``node_params``) are validated first: ranges, and safety limits only tightened.

    A committed change is logged at info, ``parameter <name> := <value>``; a refusal at warn
    (at most one a second, the value shortened: it may come from anyone on the domain).
    """
    prepared = []
    own = [node_params(node)]  # refuses a bad start value: one line, exit 2
    logger = node.get_logger()

    def on_set(params):
        try:
            changes = group_changes(params, '')
            checked = check_node_only(node, own[0], changes)
            changes.pop('use_sim_time', None)
            prepared[:] = [(prepare(changes), checked)]
        except ParameterError as err:
            prepared.clear()
            names = ', '.join(p.name for p in params)
            logger.warn(f'parameter {shorten(names)} refused: {shorten(err)}',
                        throttle_duration_sec=1.0)
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def post_set(params):
        while prepared:
            change, own[0] = prepared.pop()
            commit(change)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    log_accepted(node)


def log_accepted(node):
    """Log at info every parameter set the node accepted: ``parameter <name> := <value>``."""
    logger = node.get_logger()

    def post_set(params):
        for p in params:
            logger.info(f'parameter {p.name} := {shorten(_shown(p.value))}')

    node.add_post_set_parameters_callback(post_set)


def shorten(text, limit=VALUE_CHARS):
    """Cut a text that may come from anyone on the domain to ``limit`` characters."""
    text = str(text)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _shown(value):
    """Show a parameter value as a ROS user writes it (``-p name:=<this>``)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return '[' + ', '.join(_shown(v) for v in list(value)) + ']'
    return repr(value) if isinstance(value, float) else str(value)


def _plain(value):
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return list(value)
    return value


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
        except yaml.YAMLError:  # rcl would refuse it too, and log a line of its own first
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
_TYPE_WORDS = {'BOOL': 'true/false', 'INTEGER': 'an integer', 'DOUBLE': 'a number',
               'STRING': 'a string', 'BYTE_ARRAY': 'a list of bytes',
               'BOOL_ARRAY': 'a list of true/false', 'INTEGER_ARRAY': 'a list of integers',
               'DOUBLE_ARRAY': 'a list of numbers', 'STRING_ARRAY': 'a list of strings',
               'NOT_SET': 'no value'}
_RCLPY_TYPE = re.compile(r"Trying to set parameter '(?P<name>[^']+)' to '(?P<value>.*)' of type "
                         r"'(?P<got>\w+)', expecting type '(?:Type\.)?(?P<want>\w+)'", re.S)
_RCLPY_VALUE = re.compile(r'Invalid parameter value \((?P<value>.*)\) for parameter\. Reason: '
                          r'(?P<reason>.*): (?P<name>[\w.]+)$', re.S)
_RCLPY_RANGE = re.compile(r'Parameter \S+ out of range\.? Min: (?P<low>\S+), Max: (?P<high>\S+),')
_RCL_RULE = re.compile(
    r"Couldn't parse parameter override rule: '(?:-p |--param )?(?P<rule>[^']*)'")
_RCLPY_READ_ONLY = re.compile(r'Attempted to modify read-only parameter: (?P<name>[\w.]+)$')


def parameter_message(text, names, preferred=(), prefix=''):
    """
    Word a start-up refusal as ``parameter <name>: <reason>`` (one line).

    Parameters
    ----------
    text : str
        What the core or rclpy said (``omega: -5 is below the minimum 0.001``, ``law pid does
        not support the ball rig``, rclpy's type and range exceptions).
    names : iterable of str
        The node's parameter names, to find the one meant.
    preferred : iterable of str
        The names the user set (the overrides), chosen first when the text names several.
    prefix : str
        Group prefix the core left out (``pid.``).

    """
    text = ' '.join(str(text).split())
    names, preferred = set(names), set(preferred)
    m = _RCLPY_TYPE.fullmatch(text.rsplit(': ', 1)[0]) if 'Trying to set' in text else None
    if m:
        got, want = m['got'].upper(), m['want'].upper()
        value = repr(m['value']) if got == 'STRING' else m['value']
        return (f'parameter {m["name"]}: {value} is {_TYPE_WORDS.get(got, got)}, '
                f'expected {_TYPE_WORDS.get(want, want)}')
    m = _RCLPY_VALUE.fullmatch(text)
    if m:
        r = _RCLPY_RANGE.search(m['reason'])
        reason = (f'{m["value"]} is outside [{r["low"]}, {r["high"]}]' if r
                  else m['reason'])
        return f'parameter {m["name"]}: {reason}'
    m = _RCLPY_READ_ONLY.fullmatch(text)
    if m:
        return f'parameter {m["name"]}: read-only'
    said = re.match(r'parameter ([\w.]+)(:?) (.*)', text)
    if said:  # already named; 'parameter bag is required' gets its colon
        return text if said[2] else f'parameter {said[1]}: {said[3]}'
    head = re.match(r'([A-Za-z_][\w.]*): (.*)', text)
    if head:
        first, rest = head.groups()
        if prefix + first in names:
            return f'parameter {prefix}{first}: {rest}'
        # a law's error: 'pid: omega: ...', 'fl_flux_sum: poles needs 3 values'
        inner = re.match(r'([A-Za-z_]\w*)(: | )(.*)', rest)
        if inner and f'{first}.{inner[1]}' in names:
            reason = inner[3] if inner[2] == ': ' else rest
            return f'parameter {first}.{inner[1]}: {reason}'
    words = re.findall(r'[A-Za-z_][\w.]*', text)
    found = [w for w in words if w in names]
    found += [n for w in words for n in sorted(names) if n.endswith('.' + w)]
    found.sort(key=lambda n: n not in preferred)  # stable: what the user set first
    if found:
        return f'parameter {found[0]}: {text}'
    guess = sorted(preferred - set(SHARED) - {'use_sim_time'})
    return f'parameter {guess[0] if len(guess) == 1 else "?"}: {text}'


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
    rule = _RCL_RULE.search(str(err))
    if rule:  # rcl could not parse a -p value
        name = rule['rule'].split(':=', 1)[0].split(':')[-1]
        return (f'parameter {name}: cannot parse -p {rule["rule"]} (the value is YAML: a '
                'number, true/false, a string or a list [a, b])')
    if isinstance(err, RuntimeError):  # rcl refused the command line otherwise
        return str(err).strip().splitlines()[0]
    return parameter_message(str(err), names, preferred)
