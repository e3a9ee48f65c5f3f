"""
The sampled signals that cross the loop, as plain arrays (the message mapping of the nodes).

``Measurement`` is what the ``sensors`` topic carries, ``FluxEstimate`` the ``flux`` topic and
``Reference`` the ``reference`` topic; every field is per coil or per DOF in the order of the
plant's ``COILS`` and ``DOFS``.
"""

from dataclasses import dataclass

import numpy as np


@dataclass
class Measurement:
    """
    One sensor sample.

    Attributes
    ----------
    stamp_ns : int
        Sample time [ns].
    gaps : ndarray, shape (ncoil,)
        Measured air gaps [m].
    gap_rates : ndarray, shape (ncoil,)
        Measured gap rates [m/s].
    currents : ndarray, shape (ncoil,)
        Measured coil currents [A].

    """

    stamp_ns: int
    gaps: np.ndarray
    gap_rates: np.ndarray
    currents: np.ndarray

    @property
    def t(self):
        """Sample time [s]."""
        return self.stamp_ns * 1e-9


@dataclass
class FluxEstimate:
    """
    Estimated coil fluxes of one sample.

    Attributes
    ----------
    stamp_ns : int
        Stamp of the sensor sample it came from [ns].
    flux : ndarray, shape (ncoil,)
        Estimated fluxes [Wb].
    force : ndarray, shape (ncoil,)
        Estimated magnet forces [N].

    """

    stamp_ns: int
    flux: np.ndarray
    force: np.ndarray


@dataclass
class Reference:
    """
    Desired motion per DOF and its first three derivatives.

    Attributes
    ----------
    position, velocity, acceleration, jerk : ndarray, shape (ndof,)
        [m or rad] and their time derivatives.

    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def hold(cls, position):
        """Build a constant reference at ``position``."""
        position = np.asarray(position, dtype=float)
        zero = np.zeros_like(position)
        return cls(position, zero, zero.copy(), zero.copy())
