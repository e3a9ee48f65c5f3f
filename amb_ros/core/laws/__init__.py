"""The control laws, one module per paper, and the ``LAWS`` registry."""

from .backstepping import Backstepping
from .base import Law, LawError
from .clf import ClfPraly, ClfSontag
from .digital_inversion import DigitalInversion
from .explicit_fl import ExplicitFl
from .feedback_linearization import FluxProduct, FluxSum
from .pid import Pid
from ..params import lookup

LAWS = {cls.NAME: cls for cls in (FluxSum, FluxProduct, Backstepping, DigitalInversion,
                                  ClfPraly, ClfSontag, ExplicitFl, Pid)}


def make_law(name, plant, gains=None, dt=1e-4):
    """
    Build and configure a law by registry name (raises LawError with the reason).

    Parameters
    ----------
    name : str
        One of ``LAWS``.
    plant : Plant
        The controller's model of the rig.
    gains : dict or Params, optional
        Gains of the law.
    dt : float
        Sample period [s].

    """
    try:
        cls = lookup(LAWS, name, 'control law')
    except ValueError as err:
        raise LawError(str(err)) from None
    return cls(plant, gains, dt)


def laws_for(plant_name):
    """Names of the laws that support a rig."""
    return sorted(n for n, cls in LAWS.items() if plant_name in cls.PLANTS)


__all__ = ['LAWS', 'Law', 'LawError', 'laws_for', 'make_law']
