"""
The closed loop in one process, sample for sample what the node network does in lockstep.

Order of one sample k (the same as the nodes): the plant publishes ``sensors`` and the truth
of k; the flux estimator answers with ``flux`` of k (it propagates with the voltage of k-1);
the controller answers with ``voltage`` of k; the disturbance node gives the wrench of k;
the plant integrates to k+1.
"""

from dataclasses import dataclass, field

import numpy as np

from .controller_core import ControllerCore
from .disturbances import DisturbanceGenerator
from .estimators import FluxEstimator
from .plant_runner import PlantRunner
from .plants import make_plant


@dataclass
class Run:
    """
    Everything one simulated run produced, as arrays over the samples.

    Per sample k (shape (n,) or (n, ncoil) / (n, ndof)): ``stamp_ns``; measured ``gaps``,
    ``gap_rates``, ``currents``; estimated ``flux_est``, ``force_est``; commanded
    ``voltage``; truth ``q``, ``qd``, ``Q``, ``flux``, ``force``; ``wrench`` (n, 6);
    ``injection``; ``reference`` (n, ndof); ``touchdown``, ``saturated``, ``fallback`` flags;
    ``law`` names; ``shadow`` per shadow law (n, ncoil).
    """

    scenario: str
    model: str
    dofs: tuple
    coils: tuple
    rate_hz: float
    law_output: str
    arrays: dict = field(default_factory=dict)
    laws: list = field(default_factory=list)
    shadow: dict = field(default_factory=dict)
    plant: object = None

    def __getitem__(self, key):
        return self.arrays[key]


class Loop:
    """
    The five node cores of one scenario, wired in lockstep order.

    Parameters
    ----------
    scenario : Scenario
        Loaded (and overridden) scenario.

    """

    def __init__(self, scenario):
        scenario.validate()
        self.scenario = scenario
        model = scenario.model()
        self.rate_hz = scenario.rate_hz()
        options = scenario.plant_options()
        self.plant = make_plant(model, scenario.rig('plant'), options)
        self.runner = PlantRunner(self.plant, self.rate_hz)
        dt = self.runner.dt
        self.estimator = FluxEstimator(make_plant(model, scenario.rig('flux_estimator')),
                                       scenario.estimator_params(), dt)
        params, gains = scenario.controller_params()
        self.controller = ControllerCore(make_plant(model, scenario.rig('controller')),
                                         params, gains, dt)
        self.disturbance = DisturbanceGenerator(scenario.disturbance_params(), dt,
                                                self.plant.ndof)
        self.last_voltage = None

    def step(self):
        """Run one sample; return its record as a dict of arrays and scalars."""
        runner = self.runner
        t = runner.stamp_ns * 1e-9
        runner.injection = self.disturbance.injection(t)
        meas, truth = runner.sample()
        flux = self.estimator.update(meas, self.last_voltage)
        command, info, shadow = self.controller.compute(meas, flux)
        wrench = self.disturbance.wrench(t)
        runner.advance(command, wrench)
        self.last_voltage = command
        return {'meas': meas, 'truth': truth, 'flux': flux, 'command': command,
                'info': info, 'shadow': shadow, 'wrench': wrench,
                'reference': self.controller.ref.position,
                'touchdown': runner.touchdown, 'saturated': runner.saturated}


def simulate(scenario, duration=None):
    """
    Run a scenario in process.

    Parameters
    ----------
    scenario : Scenario
        Loaded (and overridden) scenario.
    duration : float, optional
        Run length [s]; the scenario's ``run_duration`` by default.

    Returns
    -------
    Run

    """
    loop = Loop(scenario)
    plant = loop.plant
    n = int(round((duration if duration is not None else scenario.duration()) * loop.rate_hz))
    nc, nd = plant.ncoil, plant.ndof
    names = {'gaps': nc, 'gap_rates': nc, 'currents': nc, 'flux_est': nc, 'force_est': nc,
             'voltage': nc, 'q': nd, 'qd': nd, 'Q': nd, 'flux': nc, 'force': nc, 'wrench': 6,
             'injection': nd, 'reference': nd}
    arrays = {k: np.zeros((n, w)) for k, w in names.items()}
    arrays['stamp_ns'] = np.zeros(n, dtype=np.int64)
    for flag in ('touchdown', 'saturated', 'fallback'):
        arrays[flag] = np.zeros(n, dtype=bool)
    laws = []
    shadow = {name: np.zeros((n, nc)) for name in loop.controller.shadows}
    for k in range(n):
        rec = loop.step()
        meas, truth = rec['meas'], rec['truth']
        arrays['stamp_ns'][k] = meas.stamp_ns
        arrays['gaps'][k] = meas.gaps
        arrays['gap_rates'][k] = meas.gap_rates
        arrays['currents'][k] = meas.currents
        arrays['flux_est'][k] = rec['flux'].flux
        arrays['force_est'][k] = rec['flux'].force
        arrays['voltage'][k] = rec['command']
        for key in ('q', 'qd', 'Q', 'flux', 'force'):
            arrays[key][k] = truth[key]
        arrays['wrench'][k, :3], arrays['wrench'][k, 3:] = rec['wrench']
        arrays['injection'][k] = loop.runner.injection
        arrays['reference'][k] = rec['reference']
        arrays['touchdown'][k] = rec['touchdown']
        arrays['saturated'][k] = rec['saturated']
        arrays['fallback'][k] = rec['info']['fallback']
        laws.append(rec['info']['law'])
        for name, out in rec['shadow'].items():
            shadow[name][k] = out
    output = loop.controller.law.OUTPUT
    return Run(scenario.name, plant.NAME, plant.DOFS, plant.COILS, loop.rate_hz, output,
               arrays, laws, shadow, plant)
