"""
The plant side of the loop, shared by the plant node and the in-process simulator.

One sample: ``sample()`` reads the sensors and the truth at step k; ``advance(command,
wrench)`` integrates to k+1 with the command held (after the amplifier: limit, chopper or
ideal force; optionally one sample late) and the disturbance held.
"""

import numpy as np

from .amplifier import chopper_segments, clip_voltage
from .integrator import ZohStepper, single_segment
from .plants.base import MU0
from .sensors import SensorModel


class PlantRunner:
    """
    Integrate one rig sample by sample.

    Parameters
    ----------
    plant : Plant
        The rig (its ``options`` are the plant parameters).
    rate_hz : float
        Control rate [Hz]; the stamp period is ``round(1e9 / rate_hz)`` ns.

    """

    def __init__(self, plant, rate_hz):
        self.plant = plant
        self.options = plant.options
        self.period_ns = int(round(1e9 / rate_hz))
        self.dt = self.period_ns * 1e-9
        self.stepper = ZohStepper(plant, self.dt, self.options.substeps)
        self.sensors = SensorModel(plant, self.options)
        self.x = plant.initial_state()
        self.k = 0
        self.pending = np.zeros(plant.ncoil)
        self.touchdown = False
        self.saturated = False
        if self.options.amplifier == 'chopper' and self.options.v_max <= 0.0:
            raise ValueError('the chopper amplifier needs the supply voltage v_max > 0')
        self.injection = np.zeros(plant.ndof)

    def set_options(self, options):
        """Apply new realism options (validated ``PlantParams``) from the next sample on."""
        self.options = options
        self.plant.options = options
        self.plant.b_sat = float(options.b_sat)
        self.sensors.options = options
        self.stepper.refresh()

    @property
    def stamp_ns(self):
        """Stamp of the present sample k [ns]."""
        return self.k * self.period_ns

    def sample(self):
        """
        Sensor sample and truth at step k.

        Returns
        -------
        Measurement
        dict
            ``q``, ``qd``, ``Q`` (net magnetic generalized force) per DOF, ``flux`` and
            ``force`` per coil.

        """
        plant = self.plant
        meas = self.sensors.measure(self.stamp_ns, self.x, self.injection)
        q, qd, phi = plant.split(self.x)
        force = plant.force(plant.gaps(q), phi)
        truth = {'q': q.copy(), 'qd': qd.copy(), 'Q': plant.generalized_force(force),
                 'flux': phi.copy(), 'force': force}
        return meas, truth

    def advance(self, command, wrench=None):
        """
        Integrate from sample k to k+1.

        Parameters
        ----------
        command : ndarray, shape (ncoil,) or None
            Coil voltages [V] (coil forces [N] for ``ideal_force``); None applies the safe
            action (amplifiers off: 0 V, the coils free-wheel through R).
        wrench : tuple of ndarray, optional
            External ``(force, torque)`` in the rig frame [N], [N m].

        """
        plant = self.plant
        o = self.options
        if command is None:
            command = np.zeros(plant.ncoil)
        command = np.asarray(command, dtype=float)
        if o.computation_delay:
            command, self.pending = self.pending, command
        d = (plant.wrench_to_generalized(*wrench) if wrench is not None
             else np.zeros(plant.ndof))
        if o.amplifier == 'ideal_force':
            n = 2 * plant.ndof
            self.x[n:] = np.sqrt(np.maximum(command, 0.0) * MU0 * plant.area)
            plant.frozen_flux = True
            segments, self.saturated = single_segment(np.zeros(plant.ncoil)), False
        elif o.amplifier == 'chopper':
            segments, duty = chopper_segments(command, o.v_max)
            self.saturated = bool(np.any((duty >= 1.0) & (command > o.v_max)))
        else:
            v, self.saturated = clip_voltage(command, o.v_max)
            segments = single_segment(v)
        self.x, self.touchdown = self.stepper.step(self.k * self.dt, self.x, segments, d)
        self.k += 1
