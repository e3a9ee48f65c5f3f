"""
The closed loop in one process, sample for sample what the node network does in lockstep.

Order of one sample k (the same as the nodes): the plant publishes ``sensors`` and the truth
of k; the flux estimator answers with ``flux`` of k (it propagates with the voltage of k-1);
the controller answers with ``voltage`` of k; the disturbance node gives the wrench of k;
the plant integrates to k+1. ``simulate`` runs the stretches between scripted changes
(``amb sim --at T node.param:=value``) in the compiled ``loop.run_stretch``; a change is
prepared on the node's core at rig time T (refused with the reason, as a parameter set on a
running node would be) and applied at the top of that sample. ``Loop.step`` runs one sample
through the same cores the way the nodes do, one stage at a time.
"""

import math

import numpy as np

from .bag import topics as T
from .controller_core import ControllerCore
from .disturbances import DisturbanceGenerator
from .estimators import FluxEstimator
from .laws import LAWS, laws_for
from .laws.base import NINFO
from .loop import ControllerState, EstimatorState, PlantState, Trace, run_stretch
from .params import ParameterError
from .plant_runner import PlantRunner
from .plants import make_plant
from .recording import JointSeries, Recording
from .scenario import NODES, parse_value

CORE_NODES = ('plant', 'flux_estimator', 'controller', 'disturbance')


def parse_event(text):
    """
    Parse ``T node.param:=value`` (or the pair ``(T, 'node.param:=value')``).

    Returns
    -------
    (float, str, str, object)
        Rig time [s], node, parameter name (``rig.`` and ``<law>.`` nested names kept),
        typed value.

    """
    when, assignment = text if isinstance(text, tuple) else text.split(None, 1)
    try:
        when = float(when)
    except ValueError:
        raise ParameterError(f'--at: time {when!r} is not a number') from None
    if not math.isfinite(when) or when < 0.0:
        raise ParameterError(f'--at: time {when:g} must be >= 0')
    if ':=' not in assignment or '.' not in assignment.split(':=')[0]:
        raise ParameterError(f'--at {assignment!r} is not of the form node.param:=value')
    key, value = assignment.split(':=', 1)
    node, name = key.split('.', 1)
    if node not in CORE_NODES:
        raise ParameterError(f'--at: unknown node {node!r}; nodes: {", ".join(CORE_NODES)}')
    return when, node, name, parse_value(value)


def state_names(model):
    """
    Joint names of ``controller/state`` for a rig: ``<law>.<entry>`` of every law it runs.

    One fixed layout per rig, so the topic stays one array whatever law drives; the entries
    of a law that is not driving are NaN. The last joint, ``fallback``, is 1 on a sample where
    the fallback took over.
    """
    names = [f'{law}.{entry}' for law in laws_for(model) for entry in LAWS[law].STATE]
    return names + ['fallback']


class Loop:
    """
    The four loop cores of one scenario, wired in lockstep order.

    Parameters
    ----------
    scenario : Scenario
        Loaded (and overridden) scenario.

    """

    def __init__(self, scenario):
        scenario.validate()
        self.scenario = scenario
        model = self.model = scenario.model()
        self.rate_hz = scenario.rate_hz()
        self.plant = make_plant(model, scenario.rig('plant'), scenario.plant_options())
        self.runner = PlantRunner(self.plant, self.rate_hz)
        dt = self.dt = self.runner.dt
        self.estimator = FluxEstimator(make_plant(model, scenario.rig('flux_estimator')),
                                       scenario.estimator_params(), dt)
        params, gains = scenario.controller_params()
        self.controller = ControllerCore(make_plant(model, scenario.rig('controller')),
                                         params, gains, dt)
        self.disturbance = DisturbanceGenerator(scenario.disturbance_params(), dt,
                                                self.plant.ndof)
        self.cores = {'plant': self.runner, 'flux_estimator': self.estimator,
                      'controller': self.controller, 'disturbance': self.disturbance}
        self.last_voltage = None
        self.wrench_map = self.plant.wrench_map()

    def change(self, node, changes):
        """Prepare ``changes`` on a node's core and commit them for the next sample."""
        core = self.cores[node]
        core.commit(core.prepare(changes))

    # -- one sample, stage by stage (what the nodes do) ------------------------------------
    def step(self):
        """Run one sample; return its record as a dict of arrays and scalars."""
        runner = self.runner
        t = runner.stamp_ns * 1e-9
        wrench, injection = self.disturbance.table([t])
        runner.injection = injection[0]
        meas, truth = runner.sample()
        flux = self.estimator.update(meas, self.last_voltage)
        command, info, shadow = self.controller.compute(meas, flux)
        runner.advance(command, (wrench[0, :3], wrench[0, 3:]))
        self.last_voltage = command
        return {'meas': meas, 'truth': truth, 'flux': flux, 'command': command,
                'info': info, 'shadow': shadow, 'wrench': wrench[0],
                'reference': self.controller.ref, 'touchdown': runner.touchdown,
                'saturated': runner.saturated}

    # -- a stretch, compiled ---------------------------------------------------------------
    def run(self, n, events=()):
        """
        Run ``n`` samples with scripted changes.

        Parameters
        ----------
        n : int
            Samples.
        events : iterable of (float, str, str, object)
            ``(rig time [s], node, parameter, value)`` as ``parse_event`` gives them.

        Returns
        -------
        Recording

        Raises
        ------
        ParameterError
            A scripted change is refused (the message names its time and the reason).

        """
        schedule = {}
        for when, node, name, value in events:
            k = min(n, int(math.ceil(when / self.dt - 1e-9)))
            schedule.setdefault(k, {}).setdefault(node, {})[name] = value
        rec = _Record(self, n)
        k = 0
        while k < n:
            for node, changes in schedule.get(k, {}).items():
                try:
                    self.change(node, changes)
                except ParameterError as err:
                    raise ParameterError(f'at t = {k * self.dt:g} s, {node}: {err}') from None
            end = min([s for s in schedule if s > k] + [n])
            self._stretch(k, end, rec)
            k = end
        return rec.finish()

    def _stretch(self, k0, k1, rec):
        runner, est, ctl = self.runner, self.estimator, self.controller
        for core in self.cores.values():
            core.apply_pending()
        count = k1 - k0
        times = (k0 + np.arange(count)) * runner.period_ns * 1e-9
        wrench, injection = self.disturbance.table(times)
        rec.wrench[k0:k1] = wrench
        rec.injection[k0:k1] = injection
        refs = ctl.reference.table(times, out=rec.refs[k0:k1])
        noise = runner.sensors.draws(count)
        o = runner.options
        plant = PlantState(runner.plant.arrays, runner.speed, runner.amplifier,
                           float(o.v_max), bool(o.computation_delay), runner.steps,
                           runner.sensors.errors, runner.x, runner.pending_command,
                           runner.volts, runner.fractions, runner.work)
        estimator = EstimatorState(est.plant.arrays, est.blended, est.blend, est.state)
        controller = ControllerState(ctl.plant.arrays, ctl.kinds, ctl.p_all, ctl.p_off,
                                     ctl.s_all, ctl.s_off, float(ctl.params.output_limit))
        has_v = self.last_voltage is not None
        v_prev = (np.array(self.last_voltage, dtype=float) if has_v
                  else np.zeros(self.plant.ncoil))
        trace = rec.trace(ctl)
        with np.errstate(all='ignore'):
            ctl.active = run_stretch(plant, estimator, controller, runner.dt, times[0] if count
                                     else 0.0, ctl.active, ctl.reset_active, v_prev, has_v,
                                     noise, injection, wrench @ self.wrench_map.T, refs, trace,
                                     k0)
        ctl.reset_active = False
        if count:
            self.last_voltage = v_prev
            runner.touchdown = bool(trace.touchdown[k1 - 1])
            runner.saturated = bool(trace.saturated[k1 - 1])
        ctl.fallbacks += int(trace.fallback[k0:k1].sum())
        runner.k = k1
        rec.stretch_done(k0, k1, ctl)


class _Record:
    """The recording of a run being filled: the topic arrays and the stretch bookkeeping."""

    def __init__(self, loop, n):
        plant = loop.plant
        self.loop = loop
        self.n = n
        nc, nd = plant.ncoil, plant.ndof
        names = {'coils': plant.COILS, 'dofs': plant.DOFS, 'state': state_names(loop.model)}
        self.joints = {}
        for topic, (joints, fields) in T.JOINT_LAYOUT.items():
            self.joints[topic] = JointSeries.empty(names[joints], n,
                                                   tuple(f is not None for f in fields),
                                                   plant.NAME)
        self.state_names = names['state']
        j = self.joints
        self.info = np.zeros((n, NINFO))
        self.slot = np.zeros(n, dtype=np.int64)
        self.flags = {k: np.zeros(n, dtype=np.bool_)
                      for k in ('fallback', 'touchdown', 'saturated')}
        self.wrench = np.zeros((n, 6))
        self.injection = j[T.SENSOR_INJECTION].position
        self.refs = np.empty((n, 4, nd))  # filled per stretch by the reference table
        self.shadow = {}          # law name -> (n, nc) command, NaN where not shadowing
        self.driver = np.zeros(n, dtype=np.int64)  # index into law_names per sample
        self.law_names = []
        self._shadow_rows = None
        self.nc = nc

    def trace(self, ctl):
        """Return the kernel's view of the arrays (shadows of this stretch's slots)."""
        j = self.joints
        s, f, v = j[T.SENSORS], j[T.FLUX], j[T.VOLTAGE]
        rotor, coils = j[T.TRUTH_ROTOR], j[T.TRUTH_COILS]
        nshadow = len(ctl.slots) - 2
        if self._shadow_rows is None or self._shadow_rows.shape[1] != nshadow:
            # Reused while the shadow count stays: each stretch writes only its own rows.
            self._shadow_rows = np.full((self.n, nshadow, self.nc), np.nan)
        return Trace(s.position, s.velocity, s.effort, f.position, f.effort, v.effort,
                     rotor.position, rotor.velocity, rotor.effort, coils.position,
                     coils.effort, self.info, self._shadow_rows, self.slot,
                     self.flags['fallback'], self.flags['touchdown'], self.flags['saturated'])

    def stretch_done(self, k0, k1, ctl):
        """Name the driving law per sample and keep the shadows of the stretch."""
        codes = np.array([self._code(law.NAME) for law in ctl.slots[:2]])
        self.driver[k0:k1] = codes[self.slot[k0:k1]]
        for j, law in enumerate(ctl.slots[2:]):
            rows = self.shadow.setdefault(law.NAME, np.full((self.n, self.nc), np.nan))
            rows[k0:k1] = self._shadow_rows[k0:k1, j]

    def _code(self, name):
        if name not in self.law_names:
            self.law_names.append(name)
        return self.law_names.index(name)

    def finish(self):
        """Stamps, reference, law state and shadows into topics; the Recording."""
        loop, n = self.loop, self.n
        stamps = np.arange(n, dtype=np.int64) * loop.runner.period_ns
        for series in self.joints.values():
            series.stamp_ns = series.bag_ns = stamps
        ref = self.joints[T.REFERENCE]
        ref.position, ref.velocity, ref.effort = self.refs[:, 0], self.refs[:, 1], self.refs[:, 2]
        state = self.joints[T.CONTROLLER_STATE].position
        state[:] = np.nan
        column = {name: k for k, name in enumerate(self.state_names)}
        for code, law in enumerate(self.law_names):
            rows = self.driver == code
            for e, entry in enumerate(LAWS[law].STATE):
                state[rows, column[f'{law}.{entry}']] = self.info[rows, e]
        state[:, -1] = self.flags['fallback']
        for law, rows in self.shadow.items():
            kept = ~np.isnan(rows[:, 0])
            self.joints[T.SHADOW_PREFIX + law] = JointSeries(
                list(loop.plant.COILS), stamps[kept], stamps[kept], np.zeros((kept.sum(), 0)),
                np.zeros((kept.sum(), 0)), rows[kept], loop.plant.NAME)
        first = np.flatnonzero(np.r_[True, self.driver[1:] != self.driver[:-1]]) if n else []
        changes = [(int(stamps[k]), self.law_names[self.driver[k]])
                   for k in first]  # the driving law's changes
        custom = {'model': loop.model, 'scenario': loop.scenario.name,
                  'rate_hz': loop.rate_hz, 'law_output': loop.controller.law.OUTPUT,
                  'source': 'amb sim', 'rig': loop.scenario.rig('plant')}
        return Recording(
            joints={T.bag_topic(t): s for t, s in self.joints.items()},
            wrenches={T.bag_topic(T.DISTURBANCE): (stamps, self.wrench)},
            strings={T.bag_topic(T.ACTIVE_LAW): changes},
            counts={}, custom=custom, samples=dict(self.flags), storage='')


def simulate(scenario, duration=None, events=()):
    """
    Run a scenario in process.

    Parameters
    ----------
    scenario : Scenario
        Loaded (and overridden) scenario.
    duration : float, optional
        Run length [s]; the scenario's ``run_duration`` by default.
    events : iterable
        Scripted changes, ``(T, 'node.param:=value')`` pairs or parsed tuples.

    Returns
    -------
    Recording

    """
    loop = Loop(scenario)
    n = int(round((duration if duration is not None else scenario.duration()) * loop.rate_hz))
    parsed = [e if len(e) == 4 else parse_event(e) for e in events]
    return loop.run(n, parsed)


__all__ = ['Loop', 'NODES', 'parse_event', 'simulate', 'state_names']
