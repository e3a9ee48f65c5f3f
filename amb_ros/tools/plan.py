"""
The plan of a run: its nodes, their parameters and clocks, the start and the stop order.

``amb run`` (``launcher``) and ``launch/amb.launch.py`` both build their nodes from
``run_plan``, so a launch does what ``amb run`` does: the timing, the run length
(``run_steps``), the plant's lockstep protocol (``wait_for_disturbance``, ``wait_for_flux``,
``hold_at_end``), the recorder's bag and sample count, ``use_sim_time`` on the recorder in
lockstep, the rig's own ``/clock`` in a namespace, and the order. Nothing here imports ROS.
"""

from dataclasses import dataclass
from pathlib import Path

from ..core.scenario import NODES, node_fqn, normalize_namespace

#: The order the nodes start in: the recorder first (it misses nothing), the plant last.
START_ORDER = ('recorder', 'controller', 'flux_estimator', 'disturbance', 'plant')
#: The order they stop in: the plant first, the recorder last (it keeps every message).
STOP_ORDER = ('plant', 'disturbance', 'controller', 'flux_estimator', 'recorder')


@dataclass(frozen=True)
class RunPlan:
    """
    What a run starts.

    Attributes
    ----------
    namespace : str
        The rig's namespace (``/`` or ``/rig1``).
    timing : str
        ``lockstep`` or ``realtime``.
    nodes : dict
        Node name -> its parameter tree (nested, as a params file holds it).

    """

    namespace: str
    timing: str
    nodes: dict

    start_order = START_ORDER
    stop_order = STOP_ORDER

    def use_sim_time(self, node):
        """Whether ``node`` follows the rig's ``/clock``."""
        return bool(self.nodes[node].get('use_sim_time', False))

    def remappings(self):
        """``[(from, to)]`` of every node: the rig's own clock in a namespace."""
        ns = self.namespace.rstrip('/')
        return [('/clock', f'{ns}/clock')] if ns else []

    def write(self, prefix='amb_run_'):
        """Write ``sections`` as a temporary ROS params file; return its path."""
        import tempfile
        import yaml
        with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix=prefix,
                                         delete=False) as handle:
            yaml.safe_dump(self.sections(), handle, default_flow_style=None)
        return Path(handle.name)

    def sections(self):
        """Return the params file of the run: ``{full node name: {'ros__parameters': tree}}``."""
        return {node_fqn(node, self.namespace): {'ros__parameters': values}
                for node, values in self.nodes.items()}


def run_plan(scenario, timing, duration, bag, storage='mcap', namespace=None, priority=0):
    """
    Plan the run of a scenario.

    Every node gets the scenario's parameters as rcl gives them to it (its sections merged in
    file order, the overrides last) and this run's settings. A lockstep run of N samples is
    ended by its recorder: the plant holds its writers after the last sample
    (``hold_at_end``) until the recorder, told N (``lockstep_samples``), has every sample of
    every loop topic. The recorder follows ``/clock`` in lockstep (it stamps the bag from the
    rig's clock); the loop nodes take their time from the sample stamps.

    Parameters
    ----------
    scenario : Scenario
        Loaded, overridden scenario.
    timing : str
        ``lockstep`` or ``realtime``.
    duration : float
        Run length [s] of rig time (0 in realtime: until stopped).
    bag : str or Path
        Bag folder for the recorder.
    storage : str
        ``mcap`` or ``sqlite3``.
    namespace : str, optional
        The rig's namespace (default: the scenario's).
    priority : int
        ``realtime_priority`` of every node (0: the normal scheduler).

    Returns
    -------
    RunPlan

    """
    namespace = scenario.namespace if namespace is None else normalize_namespace(namespace)
    rate = scenario.rate_hz()
    nodes = {}
    for node in NODES:
        values = scenario.params(node, namespace)
        values.pop('run_duration', None)
        values['timing'] = timing
        if timing == 'lockstep' and node == 'recorder':
            values['use_sim_time'] = True
        if priority:
            values['realtime_priority'] = int(priority)
        nodes[node] = values
    plant = nodes['plant']
    plant['expected_subscribers'] = 3
    plant['wait_for_disturbance'] = True
    plant['wait_for_flux'] = True  # lockstep: a restarted estimator loses no sample
    if timing == 'lockstep' or duration > 0.0:  # realtime too: counted from the first sample
        plant['run_steps'] = int(round(duration * rate))
    nodes['recorder'].update(path=str(bag), storage=storage)
    if timing == 'lockstep' and plant.get('run_steps'):  # the recorder ends the run
        plant['hold_at_end'] = True
        nodes['recorder'].update(lockstep_samples=plant['run_steps'], rate_hz=float(rate))
    return RunPlan(namespace, timing, nodes)
