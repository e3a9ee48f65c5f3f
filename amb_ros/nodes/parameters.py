"""
ROS parameters of the nodes: declared from the core's dataclasses, validated, staged.

Start values are checked before the node runs (one line, exit 2); a runtime set is prepared
and refused with the reason, or committed by the core at its next sample.
"""

import sys
from pathlib import Path

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from ..core.params import TIMINGS, ParameterError, lookup
from ..core.plants import PLANTS, make_plant
from ..core.scenario import NODE_PARAMS, SHARED, RosParams, parse_params_file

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
            raise ParameterError(f'timing {timing!r} is not one of {", ".join(TIMINGS)}')
        if timing == 'realtime' and node.get_parameter('use_sim_time').value:
            raise ParameterError('use_sim_time:=true needs the /clock of a lockstep plant; a '
                                 'realtime node runs on wall time')
        if clock_source and node.get_parameter('use_sim_time').value:
            raise ParameterError('parameter use_sim_time: the lockstep plant publishes /clock '
                                 'itself and cannot follow it; leave use_sim_time false')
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
    cls = lookup(PLANTS, model, 'plant model')
    rig = declare_params(node, cls.Rig, 'rig.', read_only=True, writable=('rotor_speed',))
    return make_plant(model, rig, options)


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
    return cls.from_dict({name: _plain(node.get_parameter(name).value)
                          for name, _, _ in cls.specs() if node.has_parameter(name)})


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
    """
    prepared = []
    own = [node_params(node)]  # refuses a bad start value: one line, exit 2

    def on_set(params):
        try:
            changes = group_changes(params, '')
            checked = check_node_only(node, own[0], changes)
            changes.pop('use_sim_time', None)
            prepared[:] = [(prepare(changes), checked)]
        except ParameterError as err:
            prepared.clear()
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def post_set(params):
        while prepared:
            change, own[0] = prepared.pop()
            commit(change)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)


def _plain(value):
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return list(value)
    return value


def params_files(args):
    """``--params-file`` paths of a command line (``args``, else ``sys.argv``)."""
    argv = list(sys.argv[1:] if args is None else args)
    return [argv[k + 1] for k, a in enumerate(argv[:-1]) if a == '--params-file']


def check_params_files(args):
    """Refuse a params file that cannot be read or parsed, before rcl does it (ParameterError)."""
    for path in params_files(args):
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as err:
            raise ParameterError(f'params file {path}: cannot read it ({err})') from None
        parse_params_file(text, path)


def check_overrides(node):
    """Refuse parameter overrides the node does not declare (but the shared ``/**`` keys)."""
    declared = node._parameters
    unknown = sorted(name for name in node._parameter_overrides
                     if name not in declared and name.split('.')[0] not in SHARED
                     and not name.startswith('qos_overrides.'))
    if unknown:
        raise ParameterError(f'unknown parameter(s) {", ".join(unknown)} for node '
                             f'{node.get_name()}; valid: {", ".join(sorted(declared))}')
