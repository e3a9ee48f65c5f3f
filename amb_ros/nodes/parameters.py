"""
ROS parameters of the nodes: declared from the core's dataclasses, validated, staged.

A runtime set is prepared and refused with the reason (logged at warn, throttled), or
committed by the core at its next sample (logged at info). The wording of a refused value,
``parameter <name>: <reason>``, is made here (``parameter_message``); the checks a node's
command line gets at start-up are in ``startup_checks``.
"""

import re

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from ..core.params import TIMINGS, ParameterError, lookup
from ..core.plants import PLANTS, make_plant
from ..core.scenario import NODE_PARAMS, SHARED, RosParams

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


#: The runtime rule of a safety limit, as ``additional_constraints`` says it.
SAFETY_RULES = {'upper': 'a safety limit: only lowered while the node runs (raising it needs '
                         'a restart)',
                'upper0': 'a safety limit, 0 = unlimited: only lowered while the node runs '
                          '(raising it or setting 0 needs a restart)'}


def constraints(default, meta):
    """
    Return what the range fields of a descriptor cannot say, as ``additional_constraints``.

    The choices of a string (``one of: pid, fl_flux_sum``), the range of each item of an array
    (a descriptor's ranges apply to scalars only), the item count, and a safety limit's rule.
    """
    out = []
    if meta.get('choices'):
        out.append(f'one of: {", ".join(meta["choices"])}')
    low, high = meta.get('low'), meta.get('high')
    if isinstance(default, tuple):
        if low is not None and high is not None:
            out.append(f'each item in [{low:g}, {high:g}]')
        out.append(f'at most {meta.get("max_items")} items')
    if meta.get('safety') in SAFETY_RULES:
        out.append(SAFETY_RULES[meta['safety']])
    return '; '.join(out)


def descriptor(name, default, meta):
    """
    ROS parameter descriptor of one dataclass field.

    The unit goes into the description, a scalar's range into the range field, the rest into
    ``additional_constraints`` (``constraints``).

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
    desc = ParameterDescriptor(name=name, description=text,
                               read_only=bool(meta.get('read_only')),
                               additional_constraints=constraints(default, meta))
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

    ``clock_source``: the node publishes the rig's ``/clock`` in lockstep (the plant). With
    ``use_sim_time:=true`` (a launch file's idiom for every node) it stays on wall time
    (``stay_on_wall_time``): its own timers would otherwise wait on the clock they drive.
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
            node.stay_on_wall_time()  # it is the /clock source: accepted, said at start-up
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
RCL_RULE = re.compile(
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
