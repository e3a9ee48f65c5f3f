"""
What every node shares: parameters, message conversions, diagnostics, QoS, ``main()``.

Parameters come from the core's dataclasses; ``main()`` is the Jazzy idiom.

No physics or control math lives here or in any node; they gather, call the core, publish.
"""

import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from ..core.params import TIMINGS, ParameterError, lookup
from ..core.plants import PLANTS, make_plant
from ..core.scenario import NODE_PARAMS, SHARED, RosParams, parse_params_file
from ..core.signals import Measurement

#: Loop topics: reliable, keep-last 1000. A lockstep loop has one sample in flight; in realtime
#: the writer's history must cover the recorder's longest stall (a 200 ms pause of a Python
#: process at 500 Hz is 100 samples, and keep-last 100 lost samples then).
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Subscriptions of the loop nodes: shallow, so a node that fell behind works on the newest
#: samples instead of a backlog (deep queues made the realtime loop unstable).
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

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


def declare_structural(node, with_timing=True):
    """Declare ``model``, ``rate_hz`` (and ``timing``) read-only; return their values."""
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


def accept_sensors(node, msg):
    """
    Validate a ``sensors`` message for a node; count and log a rejection.

    Returns
    -------
    Measurement or None
        None when the message was rejected (``node.counts['rejected']`` incremented).

    """
    try:
        return read_sensors(msg, node.plant.COILS)
    except BadMessage as err:
        node.counts['rejected'] += 1
        node.get_logger().warn(f'sensors rejected: {err}', throttle_duration_sec=1.0)
        return None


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


def stamp_ns(msg):
    """``header.stamp`` of a message in [ns]."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def set_stamp(msg, ns):
    """Set ``header.stamp`` from [ns]."""
    msg.header.stamp.sec = int(ns // 1_000_000_000)
    msg.header.stamp.nanosec = int(ns % 1_000_000_000)


def joint_state(ns, names, position=(), velocity=(), effort=(), frame_id=''):
    """Build a stamped JointState from arrays."""
    msg = JointState()
    set_stamp(msg, ns)
    msg.header.frame_id = frame_id
    msg.name = names if isinstance(names, list) else list(names)
    for field, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        if len(values):
            setattr(msg, field, values.tolist() if isinstance(values, np.ndarray)
                    else [float(v) for v in values])
    return msg


class BadMessage(ValueError):
    """A message that is rejected (wrong names or length, non-finite, out of range)."""


def read_joint(msg, names, fields, bounds=None):
    """
    Validate a JointState against the expected names and return the requested arrays.

    Parameters
    ----------
    msg : JointState
        Incoming message.
    names : sequence of str
        Expected joint names, in order.
    fields : sequence of str
        Fields to return (``position``, ``velocity``, ``effort``); each must have one value per
        name.
    bounds : dict of str to (float, float), optional
        Physical bounds per field.

    Raises
    ------
    BadMessage
        With the reason.

    """
    if msg.name != (names if isinstance(names, list) else list(names)):
        raise BadMessage(f'names {list(msg.name)} != {list(names)}')
    out = []
    for field in fields:
        values = np.asarray(getattr(msg, field), dtype=float)
        if values.size != len(names):
            raise BadMessage(f'{field} has {values.size} values, expected {len(names)}')
        low, high = bounds.get(field, (-np.inf, np.inf)) if bounds else (-np.inf, np.inf)
        smallest, largest = values.min(), values.max()
        if not (np.isfinite(smallest) and np.isfinite(largest)):  # NaN propagates to min/max
            raise BadMessage(f'{field} is not finite')
        if smallest < low or largest > high:
            raise BadMessage(f'{field} outside [{low:g}, {high:g}]')
        out.append(values)
    return out


def read_sensors(msg, coils):
    """
    Validate a ``sensors`` message and return its ``Measurement`` (raises BadMessage).

    Gaps must be finite and within (0, 1 m); rates and currents finite.
    """
    gaps, rates, currents = read_joint(msg, coils, ('position', 'velocity', 'effort'),
                                       {'position': (0.0, 1.0)})
    return Measurement(stamp_ns(msg), gaps, rates, currents)


class Diagnostics:
    """
    Publish one node's ``/diagnostics`` status at 1 Hz.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    values : callable
        Returns ``(level, message, dict of key -> value)``.

    """

    def __init__(self, node, values):
        self.node = node
        self.values = values
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.timer = node.create_timer(1.0, self.publish)

    def publish(self):
        """Publish the present status."""
        level, message, values = self.values()
        status = DiagnosticStatus(level=bytes([level]), name=self.node.get_fully_qualified_name(),
                                  message=message, hardware_id='amb_ros',
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)


class RateMeter:
    """Measured loop rate over the last diagnostics period [Hz]."""

    def __init__(self):
        self.count = 0
        self.since = time.monotonic()

    def tick(self):
        """Count one loop iteration."""
        self.count += 1

    def rate(self):
        """Return the rate since the last call and restart."""
        now = time.monotonic()
        rate = self.count / max(now - self.since, 1e-9)
        self.count, self.since = 0, now
        return rate


def make_executor():
    """
    Build the executor chosen by measurement (``amb bench``): the EventsExecutor.

    ``AMB_EXECUTOR=single`` selects the SingleThreadedExecutor instead.
    """
    if os.environ.get('AMB_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


class StopSignals:
    """
    SIGINT and SIGTERM only ask the node to stop; the spin loop ends it cleanly.

    rclpy's own handler shuts the context down at once, under callbacks still running (a timer
    then publishes on a dead context: ``[FATAL] Exception in 'timers' callback``, or
    ``EventsExecutor.spin_once`` raises). Here the signal sets a flag; the loop, which wakes at
    least every 50 ms, sees it between callbacks, closes the node and shuts rclpy down. Before
    the loop spins (kernels loading, the node being built) a signal interrupts at once, which
    ``run_node`` catches: the same clean exit, without waiting for the kernels.
    """

    def __init__(self):
        from . import early_signals  # a signal during the imports
        self.received = early_signals[-1] if early_signals else None
        self.deferred = False  # True while spinning and closing: only the flag is set
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self.handle)

    def handle(self, signum, frame):
        """Remember the signal; interrupt the start-up, which has nothing to close yet."""
        self.received = signum
        if not self.deferred:
            self.deferred = True  # one interruption only
            raise KeyboardInterrupt

    def __bool__(self):
        return self.received is not None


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


def orphan_cleanup():
    """
    ``amb run`` died (parent-death signal): remove the run's params file it left behind.

    The launcher names the file in ``AMB_RUN_PARAMS`` and its own PID in ``AMB_RUN_PARENT``.
    """
    path, parent = os.environ.get('AMB_RUN_PARAMS'), os.environ.get('AMB_RUN_PARENT')
    if path and parent and str(os.getppid()) != parent:
        Path(path).unlink(missing_ok=True)


def run_node(factory, args=None, kernels=False):
    """
    Spin a node with the Jazzy ``main()`` idiom and a finite timeout (EventsExecutor trap).

    SIGINT and SIGTERM end it cleanly with exit 0 (``StopSignals``); a bad params file or
    parameter prints one line and exits 2.

    Parameters
    ----------
    factory : callable
        Builds the node (after ``rclpy.init``).
    args : list of str, optional
        Command-line arguments (``--ros-args ...``).
    kernels : bool
        Load the core's compiled kernels before joining the graph (the loop nodes).

    Returns
    -------
    int
        Exit code: 0, 1 when the node stopped on an error it reported, 2 on bad input.

    """
    stop = StopSignals()
    name = Path(sys.argv[0]).stem or factory.__module__.rsplit('.', 1)[-1]  # plant, ...
    node = None
    code = 0
    started = False
    try:
        if stop:
            raise KeyboardInterrupt
        check_params_files(args)
        if kernels:
            from ..core.warmup import compile_kernels
            compile_kernels(stretch=False)
        started = None  # rclpy.init refusing the command line is bad input
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        started = True
        if not stop:
            node = factory()
            check_overrides(node)
        if node is not None and not stop:
            executor = make_executor()
            executor.add_node(node)
            stop.deferred = True
            while not stop and rclpy.ok() and not getattr(node, 'finished', False):
                executor.spin_once(timeout_sec=0.05)
            code = 0 if stop else getattr(node, 'exit_code', 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        stop.deferred = True
    except (ParameterError, ParameterException, ValueError) as err:  # bad input: one line
        stop.deferred = True
        print(f'{name}: error: {err}', file=sys.stderr, flush=True)
        code = 2
    except RuntimeError as err:  # rcl refused the command line (e.g. a params file)
        stop.deferred = True
        if started is not None:
            raise
        print(f'{name}: error: {str(err).splitlines()[0]}', file=sys.stderr, flush=True)
        code = 2
    finally:
        stop.deferred = True  # closing is never interrupted
        if node is not None:
            close = getattr(node, 'close', None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        orphan_cleanup()
    if kernels:
        # Everything is closed; skip the interpreter's teardown of the compiled kernels
        # (0.3-0.6 s), so a loop node still exits well within a second of SIGINT/SIGTERM.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
