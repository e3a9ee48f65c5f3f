"""How a node executable runs: the executor, signals, the Jazzy ``main()`` idiom, clean exit."""

import contextlib
import os
import signal
import sys
from pathlib import Path

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from ..core.params import ParameterError
from . import intraprocess
from .diagnostics import startup_summary
from .scheduling import apply_priority
from .startup_checks import check_overrides, check_params_files, start_error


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


def orphan_cleanup(signalled):
    """
    ``amb run`` died (parent-death signal): remove the run's params file it left behind.

    The launcher names the file in ``AMB_RUN_PARAMS``, and removes it itself before it stops
    its nodes; a node stopped by a signal that still finds the file was therefore orphaned (a
    kill -9 of ``amb run``). Whether the parent is still there cannot tell: the parent-death
    signal comes as the launcher's first thread exits, and while its other threads exit the
    node's parent is still the launcher's PID.

    Parameters
    ----------
    signalled : bool
        The node stopped on SIGINT or SIGTERM.

    """
    path = os.environ.get('AMB_RUN_PARAMS')
    if path and signalled:
        Path(path).unlink(missing_ok=True)


def _build(factory, partial):
    """
    Call ``factory``; a node class is built in two steps, so ``partial`` holds it meanwhile.

    A node whose ``__init__`` refuses a parameter is then at hand: its parameter names word the
    error line, and it is destroyed (its publishers and services) before rclpy shuts down.
    """
    if not isinstance(factory, type):
        return factory()
    node = factory.__new__(factory)
    partial.append(node)
    node.__init__()
    return node


def schedule(nodes):
    """
    Put the process on ``SCHED_FIFO`` at the highest ``realtime_priority`` of its nodes.

    A refusal is said once per node (warning) and on ``/diagnostics`` (``scheduler``); the
    nodes run on the normal scheduler then.
    """
    priority = max(node.realtime_priority for node in nodes)
    scheduler = apply_priority(priority)
    for node in nodes:
        node.scheduler = scheduler
        if priority > 0:
            node.summary['scheduler'] = scheduler
        if scheduler.startswith('refused'):
            node.get_logger().warn(f'realtime_priority {priority} {scheduler}; running on the '
                                   f'normal scheduler')


def run_node(factory, args=None, kernels=False):
    """
    Spin a node (or several) with the Jazzy ``main()`` idiom and a finite timeout.

    SIGINT and SIGTERM end it cleanly with exit 0 (``StopSignals``); a bad params file or
    parameter prints one line on stderr, ``<executable>: error: parameter <name>: <reason>``,
    and exits 2.

    Parameters
    ----------
    factory : callable or sequence of callable
        Builds the ``AmbNode`` (after ``rclpy.init``); several run in one process on one
        executor (``container``), until the first of them finishes.
    args : list of str, optional
        Command-line arguments (``--ros-args ...``).
    kernels : bool
        Load the core's compiled kernels before joining the graph (the loop nodes).

    The process ends here once everything is closed (``os._exit``), with exit code 0, 1 when a
    node stopped on an error it reported, 2 on bad input.

    """
    stop = StopSignals()
    factories = list(factory) if isinstance(factory, (list, tuple)) else [factory]
    name = Path(sys.argv[0]).stem or factories[0].__module__.rsplit('.', 1)[-1]  # plant, ...
    nodes = []
    partial = []  # the node being built, to name a refused parameter and to destroy it
    code = 0
    started = False
    executor = None
    run_over = False  # a node ended the run itself (each node then lets its readers ack)
    try:
        if stop:
            raise KeyboardInterrupt
        check_params_files(args)
        if kernels:
            from ..core.warmup import compile_kernels
            stop.deferred = True  # numba's callbacks would print a KeyboardInterrupt and go on
            compile_kernels(stretch=False)
            stop.deferred = False
            if stop:
                raise KeyboardInterrupt
        started = None  # rclpy.init refusing the command line is bad input
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        started = True
        for make in factories:
            if stop:
                break
            partial.clear()
            nodes.append(_build(make, partial))
            partial.clear()
            check_overrides(nodes[-1], args)
        if nodes and not stop:
            schedule(nodes)
            for node in nodes:  # every check passed: say what runs
                startup_summary(node, **node.summary)
            executor = make_executor()
            for node in nodes:
                executor.add_node(node)
            if intraprocess.BUS is not None:  # a container: the turns left over are tasks
                intraprocess.BUS.attach(executor)
            stop.deferred = True
            while not stop and rclpy.ok() and not any(node.finished for node in nodes):
                executor.spin_once(timeout_sec=0.05)
            code = 0 if stop else max(node.exit_code for node in nodes)
            run_over = not stop and any(node.finished for node in nodes)
            if intraprocess.BUS is not None:  # the last samples to the readers of the process
                intraprocess.BUS.flush()
            for node in nodes:  # what is still queued (the recorder's messages)
                node.drain(lambda seconds: executor.spin_once(timeout_sec=seconds))
    except (KeyboardInterrupt, ExternalShutdownException):
        stop.deferred = True
    except (ParameterError, ParameterException, ValueError) as err:  # bad input: one line
        stop.deferred = True
        built = partial[0] if partial else (nodes[-1] if nodes else None)
        print(f'{name}: error: {start_error(err, built)}', file=sys.stderr, flush=True)
        code = 2
    except RuntimeError as err:  # rcl refused the command line (e.g. a params file)
        stop.deferred = True
        if not stop:  # else the signal interrupted a library that made it its own error
            if started is not None:
                raise
            print(f'{name}: error: {start_error(err)}', file=sys.stderr, flush=True)
            code = 2
    finally:
        stop.deferred = True  # closing is never interrupted
        if executor is not None:  # let go of the entities, so that destroying them is real
            executor.shutdown()
        for node in reversed(nodes):  # a container: the plant first, the recorder last
            node.close(run_over=run_over)
            node.destroy_node()
        if partial:  # its __init__ raised: nothing of its own to close
            with contextlib.suppress(AttributeError):  # rclpy's Node.__init__ itself failed
                partial[0].destroy_node()
        rclpy.try_shutdown()
        rclpy.get_default_context().destroy()
        orphan_cleanup(bool(stop))
    # Everything is closed (the bag finalized, the DDS participant deleted); skip the
    # interpreter's teardown: of the compiled kernels 0.3-0.6 s, of a recorder under a flood of
    # messages ~5 s (rclpy's threads), so a node exits well within a second of SIGINT/SIGTERM.
    # The participant must be deleted first: a process that ends with it alive ends its
    # threads wherever they are, one of them perhaps holding the lock of a shared-memory
    # port, and every peer that sends to that port then waits 1 s for the lock (Fast DDS's
    # timeout on an abandoned lock): a peer stopped just after could not exit within a second.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
