"""The rigs, one module each, and the ``PLANTS`` registry."""

from .ball import Ball
from .base import MU0, Plant, PlantParams
from .beam import Beam
from .disk import Disk
from .shaft import Shaft
from .zero_bias import ZeroBias
from ..params import lookup

PLANTS = {cls.NAME: cls for cls in (Beam, Disk, Shaft, ZeroBias, Ball)}


def make_plant(name, rig=None, options=None):
    """
    Build a rig by registry name.

    Parameters
    ----------
    name : str
        One of ``PLANTS``.
    rig : dict, optional
        Overrides of the rig constants.
    options : PlantParams, optional
        Realism options.

    """
    return lookup(PLANTS, name, 'plant model')(rig, options)


__all__ = ['MU0', 'PLANTS', 'Plant', 'PlantParams', 'make_plant']
