"""
The controller side of the loop: the active law, runtime switching, shadows and the fallback.

Shared by the controller node and the in-process simulator. The laws sit in slots: 0 the law
chosen by ``law``, 1 the ``fallback_law``, 2.. the ``shadow_laws``; one compiled kernel
(``control``) runs every slot of a sample. A change (law, gains, reference, shadows, rotor
speed) is prepared first (the new laws are built and configured, refused with the reason if
that fails) and applied at the top of the next sample; a switched-in law is reset to that
sample (bumpless) by the kernel. A non-finite or out-of-range output hands over to the
fallback law (reset to the sample) for good, and the event is counted once. An output of the
fallback law itself that is not sane is replaced by 0 (the fallback is reset to the sample, to
start afresh on the next): that is counted as a zeroed sample, not as another hand-over.
"""

from dataclasses import dataclass

import numpy as np

from .changes import Staged
from .jit import inline
from .laws import LAWS, LawError, make_law
from .laws.base import NINFO, reference_array
from .laws.kernels import law_compute, law_reset
from .params import ParameterError, param
from .reference import ReferenceGenerator, ReferenceParams

ACTIVE, FALLBACK = 0, 1  # slot indices; shadows follow
_REFERENCE_FIELDS = set(ReferenceParams.__dataclass_fields__)


@dataclass(frozen=True)
class ControllerParams(ReferenceParams):
    """Parameters of the controller node besides the per-law gains."""

    law: str = param('pid', '', description='active control law', choices=tuple(sorted(LAWS)))
    shadow_laws: tuple = param((), '', description='laws run in shadow on the same inputs',
                               items=str, choices=tuple(sorted(LAWS)), max_items=len(LAWS))
    fallback_law: str = param('pid', '', description='safe law after a bad output',
                              choices=tuple(sorted(LAWS)))
    output_limit: float = param(1e4, 'V or N', 0.0, 1e7,
                                'largest sane output; beyond it the fallback takes over; only '
                                'lowered at runtime', safety='upper')


@inline
def _sane(out, limit):
    for c in range(out.size):
        if not np.isfinite(out[c]) or abs(out[c]) > limit:
            return False
    return True


@inline
def control(pa, kinds, p_all, p_off, s_all, s_off, active, reset_active, t, dt, gaps, rates,
            currents, flux, ref, limit, out, info, shadow_out):
    """
    Run every law slot of one sample.

    Parameters
    ----------
    pa : PlantArrays
        The controller's model of the rig.
    kinds : ndarray of int64, shape (nslots,)
        Law kind of each slot (0 chosen law, 1 fallback, 2.. shadows).
    p_all, s_all : ndarray
        Packed constants and states of every slot.
    p_off, s_off : ndarray of int64, shape (nslots + 1,)
        Where each slot's constants and state start in ``p_all`` and ``s_all``.
    active : int
        Slot driving the coils.
    reset_active : bool
        Reset the active slot to this sample first (a switch).
    t, dt : float
        Law time and sample period [s].
    gaps, rates, currents, flux : ndarray, shape (nc,)
        Measured gaps [m], gap rates [m/s], currents [A], estimated fluxes [Wb].
    ref : ndarray, shape (4, nd)
        Reference position, velocity, acceleration, jerk.
    limit : float
        Largest sane output magnitude [V or N].
    out : ndarray, shape (nc,)
        Command.
    info : ndarray, shape (NINFO,)
        Internals of the driving law.
    shadow_out : ndarray, shape (nslots - 2, nc)
        What each shadow law would command.

    Returns
    -------
    active : int
        The slot driving the coils after this sample.
    fell_back : bool
        The driving law's output was not sane and the fallback took over (once: not when
        the fallback already drove the coils).
    zeroed : bool
        Not even the fallback's output (reset to the sample) was sane: 0 is commanded.

    """
    a = active
    if reset_active:
        law_reset(kinds[a], pa, p_all[p_off[a]:p_off[a + 1]], s_all[s_off[a]:s_off[a + 1]],
                  gaps, rates, currents, flux, ref, True)
    info[:] = 0.0
    law_compute(kinds[a], pa, p_all[p_off[a]:p_off[a + 1]], s_all[s_off[a]:s_off[a + 1]], t,
                dt, gaps, rates, currents, flux, ref, out, info)
    fell_back = False
    zeroed = False
    if not _sane(out, limit):
        fell_back = a != FALLBACK
        a = FALLBACK
        p, s = p_all[p_off[a]:p_off[a + 1]], s_all[s_off[a]:s_off[a + 1]]
        law_reset(kinds[a], pa, p, s, gaps, rates, currents, flux, ref, True)
        info[:] = 0.0
        law_compute(kinds[a], pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
        if not _sane(out, limit):
            out[:] = 0.0
            zeroed = True
    if kinds.size <= 2:
        return a, fell_back, zeroed
    scratch = np.zeros(info.size)
    for j in range(2, kinds.size):
        law_compute(kinds[j], pa, p_all[p_off[j]:p_off[j + 1]], s_all[s_off[j]:s_off[j + 1]],
                    t, dt, gaps, rates, currents, flux, ref, shadow_out[j - 2], scratch)
    return a, fell_back, zeroed


@dataclass
class _Change:
    params: ControllerParams
    gains: dict
    chosen: object = None     # new law for slot 0 (reset at the sample)
    fallback: object = None   # new fallback law
    shadows: object = None    # list of new shadow laws
    reference: bool = False
    speed: float = None


class ControllerCore(Staged):
    """
    Run the active law on each sample.

    Parameters
    ----------
    plant : Plant
        The controller's model of the rig.
    params : ControllerParams
        Law selection and reference.
    gains : dict of str to dict
        Gains per law name (missing laws use their defaults).
    dt : float
        Sample period [s].

    """

    def __init__(self, plant, params, gains, dt):
        super().__init__()
        self.plant = plant
        self.dt = dt
        self.speed = float(plant.rotor_speed)
        self.gains = {k: dict(v) for k, v in (gains or {}).items()}
        x_eq, _ = plant.equilibrium()
        self.reference = ReferenceGenerator(params, plant.ndof, x_eq[:plant.ndof])
        self.params = params
        chosen = self.build(params.law)
        # The same law as the fallback is designed once: the fallback gets its own state.
        fallback = (chosen.clone() if params.fallback_law == params.law
                    else self.build(params.fallback_law))
        self.slots = [chosen, fallback]
        self.slots += [self.build(name) for name in params.shadow_laws]
        self.active = ACTIVE
        self.reset_active = False
        self.fallbacks = 0
        self.ref = None  # the reference of the last sample computed
        self._pack()

    # -- laws ------------------------------------------------------------------------------
    def build(self, name, gains=None, speed=None):
        """Build and configure a law for this rig at rotor speed ``speed`` [rad/s] (LawError)."""
        gains = self.gains.get(name, {}) if gains is None else gains
        law = make_law(name, self.plant, gains, self.dt)
        law.operating_point(self.speed if speed is None else speed)
        return law

    @property
    def law(self):
        """Return the law driving the coils."""
        return self.slots[self.active]

    @property
    def shadows(self):
        """Shadow laws by name."""
        return {law.NAME: law for law in self.slots[2:]}

    def _pack(self):
        """Gather every slot's constants and state into the kernel's buffers (state kept)."""
        laws = self.slots
        self.kinds = np.array([law.KIND for law in laws], dtype=np.int64)
        self.p_off = np.cumsum([0] + [law.params.size for law in laws]).astype(np.int64)
        self.s_off = np.cumsum([0] + [law.state.size for law in laws]).astype(np.int64)
        self.p_all = np.concatenate([law.params for law in laws])
        self.s_all = np.concatenate([law.state for law in laws])
        for j, law in enumerate(laws):  # the laws keep views, so their state stays current
            law.params = self.p_all[self.p_off[j]:self.p_off[j + 1]]
            law.state = self.s_all[self.s_off[j]:self.s_off[j + 1]]
        self.shadow_out = np.zeros((len(laws) - 2, self.plant.ncoil))

    # -- runtime changes -------------------------------------------------------------------
    def _prepare(self, changes):
        """
        Validate a parameter set: build every law it needs first.

        Keys: the ``ControllerParams`` fields, ``<law>.<gain>`` and ``rig.rotor_speed``.
        """
        speed = changes.pop('rig.rotor_speed', None)
        fields = ControllerParams.__dataclass_fields__
        unknown = [k for k in changes if k not in fields and k.split('.')[0] not in LAWS]
        if unknown:
            raise ParameterError(f'unknown parameter(s) {", ".join(unknown)}')
        own = {k: v for k, v in changes.items() if k in fields}
        new = self.params.replace(**own) if own else self.params
        self.params.check_tightening(new)
        gains = {}
        for key, value in changes.items():
            if '.' in key:
                law, gain = key.split('.', 1)
                gains.setdefault(law, dict(self.gains.get(law, {})))[gain] = value
        for law, values in gains.items():
            LAWS[law].Gains.from_dict(values)  # validated even when not running
        change = _Change(new, gains)
        if speed is not None:
            self.plant.Rig.from_dict({**self.plant.rig.as_dict(), 'rotor_speed': speed})
            change.speed = float(speed)
        merged = {**self.gains, **gains}

        def build(name):  # at the speed the change brings, with its gains
            return self.build(name, merged.get(name, {}), change.speed)

        if new.law != self.slots[ACTIVE].NAME or new.law in gains or self.active != ACTIVE:
            change.chosen = build(new.law)
        if new.fallback_law != self.slots[FALLBACK].NAME or new.fallback_law in gains:
            change.fallback = build(new.fallback_law)
        if 'shadow_laws' in own or set(gains) & set(new.shadow_laws):
            change.shadows = [build(name) for name in new.shadow_laws]
        if set(own) & _REFERENCE_FIELDS:
            ReferenceGenerator(new, self.plant.ndof, self.reference.nominal)
            change.reference = True
        return change

    def _apply(self, change):
        self.gains.update(change.gains)
        self.params = change.params
        if change.speed is not None:
            self.speed = change.speed
            for law in self.slots:
                law.operating_point(change.speed)
        if change.reference:
            self.reference.configure(change.params)
        if change.chosen is not None:
            self.slots[ACTIVE] = change.chosen
            self.active = ACTIVE
            self.reset_active = True
        if change.fallback is not None:
            self.slots[FALLBACK] = change.fallback
        if change.shadows is not None:
            self.slots[2:] = change.shadows
        self._pack()

    # -- one sample ------------------------------------------------------------------------
    def compute(self, meas, flux):
        """
        Commands for one sample (pending changes are applied first).

        Returns
        -------
        ndarray, shape (ncoil,)
            Coil voltages [V] (forces [N] for an ideal-actuator law).
        dict
            The active law's info (``STATE``) plus ``law``, ``fallback`` (the hand-over to
            the fallback law happened at this sample) and ``zeroed`` (0 was commanded: not
            even the fallback's output was sane).
        dict of str to ndarray
            What each shadow law would have commanded.

        """
        self.apply_pending()
        t = meas.t
        ref = self.ref = self.reference(t)
        nc = self.plant.ncoil
        out, info = np.empty(nc), np.zeros(NINFO)
        phi = flux.flux if flux is not None else np.zeros(nc)
        with np.errstate(all='ignore'):
            self.active, fell_back, zeroed = control(
                self.plant.arrays, self.kinds, self.p_all, self.p_off, self.s_all, self.s_off,
                self.active, self.reset_active, float(t), float(self.dt),
                np.asarray(meas.gaps, dtype=float), np.asarray(meas.gap_rates, dtype=float),
                np.asarray(meas.currents, dtype=float), np.asarray(phi, dtype=float),
                reference_array(ref), float(self.params.output_limit), out, info,
                self.shadow_out)
        self.reset_active = False
        self.fallbacks += int(fell_back)
        law = self.law
        shadow = {s.NAME: self.shadow_out[j].copy() for j, s in enumerate(self.slots[2:])}
        details = dict(zip(law.STATE, info.tolist()), law=law.NAME, fallback=bool(fell_back),
                       zeroed=bool(zeroed))
        return out, details, shadow


__all__ = ['ControllerCore', 'ControllerParams', 'LawError']
