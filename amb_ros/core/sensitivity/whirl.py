"""
Forward and backward whirl sensitivity of a rotor in a bearing plane (directional FRF).

In the y-z plane of a bearing the two sensor channels are one complex signal ``p = y + j z``.
A rotating excitation ``p_E = A e^(j nu t)`` turns with the rotor for ``nu`` of the spin's
sign (forward whirl) and against it for the other sign (backward whirl); the directional
sensitivity is the ratio of the complex line amplitudes at the signed frequency,
``Gs(nu) = P_Vi(nu) / P_E(nu)`` (the directional frequency response of C.-W. Lee, *Vibration
Analysis of Rotors*, Kluwer 1993: for the 2x2 response ``H`` of the plane,
``Gs(nu) = (H_yy + H_zz) / 2 + j (H_zy - H_yz) / 2`` at ``nu``, and ``H(-w) = conj H(w)``).
A reciprocal plane (``H_yz = H_zy``: no gyroscopic or other skew coupling, as at standstill;
it may be anisotropic, ``H_yy != H_zz``) has ``Gs(-w) = conj Gs(w)``: forward and backward
have the same magnitude; the gyroscopic coupling of a spinning rotor splits them. The
anisotropy shows as a response at the mirrored frequency (``mirror_db``).

The excitation is a stepped sine on two channels at once, ``E_y = A sin(th)`` and
``E_z = -+ A cos(th)`` (``th = 2 pi f (t - t0)``, forward: ``p_E = -j A e^(j th)``), mapped
onto the DOFs so that only the chosen bearing's sensors see it (``E_dof = T^-1 e``, T the rows
of every bearing plane). It runs in process: the disturbance generator of the loop is replaced
by ``RotatingInjection``, which draws both channels from the plan's sine parameters (the node
network's generator excites one DOF).
"""

import numpy as np

from . import estimation as est
from .excitation import stepped_sine
from .measurement import BASE_OVERRIDES, overridden, signals
from ..disturbances import DisturbanceGenerator

WHIRLS = ('forward', 'backward')
WINDOW_S = 0.3  # least evaluated window per line [s]: 0.1 s left 0.2 dB of noise on F - B


def bearing_planes(plant):
    """
    Return the y-z planes of the rig's bearings, as rows over the DOFs.

    For the shaft the plane of each bearing from the gap rows of Mouille & Lottin eqs.
    (3)-(4) (``y = y0 + l1 psi``, ``z = z0 - l1 theta`` at the left bearing, ``y = y0 - l2
    psi``, ``z = z0 + l2 theta`` at the right one); for the disk its x-y plane.

    Returns
    -------
    dict of str to (ndarray, ndarray)
        Plane name to its two rows (nd,): the displacements ``q @ row`` [m]. Empty for a
        one-DOF rig.

    """
    if plant.NAME == 'shaft':
        return {'left': (plant.J[3].copy(), plant.J[0].copy()),
                'right': (plant.J[7].copy(), plant.J[4].copy())}
    dofs = list(plant.DOFS)
    if 'x' in dofs and 'y' in dofs:
        h, v = np.zeros(len(dofs)), np.zeros(len(dofs))
        h[dofs.index('x')] = v[dofs.index('y')] = 1.0
        return {'xy': (h, v)}
    return {}


def plane_transform(plant):
    """
    Rows of every bearing plane stacked, ``T`` (2 planes, nd), and the plane names.

    ``T q`` are the bearing displacements; with as many rows as DOFs ``T^-1`` maps a bearing
    excitation back onto the DOFs.
    """
    planes = bearing_planes(plant)
    names = list(planes)
    rows = [r for n in names for r in planes[n]]
    return np.array(rows), names


def injection_directions(plant, plane):
    """
    DOF directions of the excitation of one bearing plane, ``(d_y, d_z)`` each (nd,).

    ``T d_y`` is 1 on the plane's y row and 0 on every other row (the other bearing's
    sensors see nothing); least squares when T is not square.
    """
    T, names = plane_transform(plant)
    if plane not in names:
        raise ValueError(f'unknown bearing plane {plane!r}; {plant.NAME} has '
                         f'{", ".join(names) or "none"}')
    k = 2 * names.index(plane)
    T_inv = np.linalg.pinv(T)
    return T_inv[:, k].copy(), T_inv[:, k + 1].copy()


def sense_of(speed, whirl):
    """Sign of the excitation's frequency: + for forward at a positive (or zero) spin."""
    spin = -1.0 if speed < 0.0 else 1.0
    return spin if whirl == 'forward' else -spin


class RotatingInjection(DisturbanceGenerator):
    """
    The disturbance generator with a rotating sensor injection in one bearing plane.

    The plan's sine parameters (``injection_amplitude``, ``injection_frequency``,
    ``start_time``, their scripted changes) drive ``E = A sin(th) d_y - s A cos(th) d_z``
    with s = +1 for a positive frequency (``p_E = -j A e^(j s th)``); the force side is the
    generator's own.

    Parameters
    ----------
    params : DisturbanceParams
        Settings (``injection_kind`` sine while the excitation is on).
    dt : float
        Sample period [s].
    ndof : int
        DOFs of the rig.
    directions : (ndarray, ndarray)
        ``d_y, d_z`` (nd,) of ``injection_directions``.
    sense : float
        +1 or -1: the sign of the excitation's frequency.

    """

    def __init__(self, params, dt, ndof, directions, sense):
        self.directions = tuple(np.asarray(d, dtype=float) for d in directions)
        self.sense = float(sense)
        super().__init__(params, dt, ndof)

    def table(self, times):
        """Wrench and the rotating injection at ``times`` [s], shapes (n, 6), (n, nd)."""
        wrench, _ = super().table(times)
        p = self.params
        t = np.asarray(times, dtype=float)
        on = self._active(t) & (p.injection_kind == 'sine')
        th = 2.0 * np.pi * p.injection_frequency * np.maximum(t - p.start_time, 0.0)
        a = p.injection_amplitude
        e_y, e_z = a * np.sin(th), -self.sense * a * np.cos(th)
        d_y, d_z = self.directions
        injection = np.where(on[:, None], np.outer(e_y, d_y) + np.outer(e_z, d_z), 0.0)
        return wrench, injection


def directional_lines(p_e, p_vi, windows, sense):
    """
    Line estimates of a complex (y + j z) pair at the signed frequency of each window.

    Parameters
    ----------
    p_e, p_vi : ndarray, shape (n,), complex
        Excitation and controller input in the plane.
    windows : sequence of (int, int, int)
        Per line: first sample, count W, cycles m (the line is bin m of the W-sample DFT
        for a positive frequency, bin W - m for a negative one).
    sense : float
        Sign of the frequency.

    Returns
    -------
    dict
        ``gs`` (complex, lines), ``mirror`` (the response at the opposite frequency over the
        excitation: the anisotropy), ``coherence`` (``snr / (1 + snr)`` with the noise the
        power outside the line, its mirror and their 2nd and 3rd harmonics).

    """
    gs, mirror, coh = [], [], []
    for start, count, cycles in windows:
        spec_e = np.fft.fft(p_e[start:start + count]) / count
        spec_v = np.fft.fft(p_vi[start:start + count]) / count
        k = cycles if sense > 0 else count - cycles
        km = count - k
        gs.append(spec_v[k] / spec_e[k])
        mirror.append(spec_v[km] / spec_e[k])
        power = np.abs(spec_v) ** 2
        power[0] = 0.0
        known = {k, km} | {(h * k) % count for h in (2, 3)} | {(h * km) % count for h in (2, 3)}
        known.discard(0)
        line = power[k]
        noise = max(power.sum() - sum(power[j] for j in known), 0.0) / max(
            count - 1 - len(known), 1)
        snr = line / noise if noise > 0.0 else np.inf
        coh.append(1.0 if not np.isfinite(snr) else snr / (1.0 + snr))
    return {'gs': np.array(gs), 'mirror': np.array(mirror), 'coherence': np.array(coh)}


def directional(h, rows):
    """
    Directional sensitivity of a plane from the DOF-space response at signed frequencies.

    Parameters
    ----------
    h : ndarray, shape (m, nd, nd), complex
        ``Vi / E`` between the DOFs at the signed frequencies ``nu`` (``H(-w) = conj H(w)``).
    rows : (ndarray, ndarray)
        The plane's rows (nd,) and ``injection_directions`` columns: ``(r_y, r_z, d_y, d_z)``.

    Returns
    -------
    ndarray, shape (m,), complex
        ``(H_yy + H_zz) / 2 + j (H_zy - H_yz) / 2`` of the plane.

    """
    r_y, r_z, d_y, d_z = rows
    hyy, hyz = r_y @ h @ d_y, r_y @ h @ d_z
    hzy, hzz = r_z @ h @ d_y, r_z @ h @ d_z
    return 0.5 * (hyy + hzz) + 0.5j * (hzy - hyz)


def theory(scenario, f, plane, whirl):
    """
    Analytic directional sensitivity of one plane and whirl (the linearized sampled loop).

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (a PID or a static law, ``linearized.loop_model``); its rotor speed.
    f : array_like
        Line frequencies [Hz], > 0.
    plane, whirl : str
        Bearing plane, ``forward`` or ``backward``.

    Returns
    -------
    ndarray, shape (len(f),), complex
        Gs at the signed frequencies.
    float
        Largest closed-loop pole magnitude.

    """
    from .linearized import loop_model
    from .theory import frequency_response
    model, loop = loop_model(scenario)
    plant = loop.plant
    rows = bearing_planes(plant)[plane] + injection_directions(plant, plane)
    nu = sense_of(loop.runner.speed, whirl) * np.asarray(f, dtype=float)
    h = frequency_response(model, nu, loop.rate_hz)
    radius = float(np.max(np.abs(np.linalg.eigvals(model[0]))))
    return directional(h, rows), radius


def measure_whirl(scenario, plane, whirl, band=(1.0, 100.0), amplitude=1e-6, resolution=None,
                  limits=est.ZONE_LIMITS, min_coherence=est.MIN_COHERENCE, recording=False,
                  **options):
    """
    Measure the forward or backward directional sensitivity of a bearing plane in process.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (its rotor speed, ``rig.rotor_speed``).
    plane : str
        Bearing plane (``bearing_planes``).
    whirl : str
        ``forward`` (with the spin) or ``backward``.
    band : (float, float)
        Band [Hz].
    amplitude : float
        Radius of the rotating excitation at the bearing [m].
    resolution : float, optional
        Line spacing [Hz] (``excitation.stepped_sine``).
    limits : tuple of float
        Zone boundaries.
    min_coherence : float
        Coherence threshold of a retained line.
    recording : bool
        Return the recording, the plan and the sense too.
    **options
        Passed to ``excitation.stepped_sine`` (``lines``, ``settle``, ``window_min``: by
        default ``WINDOW_S``, three times the sensitivity's, as the sensor noise on one
        short window spread forward minus backward by 0.2 dB at standstill).

    Returns
    -------
    dict
        ``estimation.summarize`` of the plane (``dof`` is the plane's name) plus ``whirl``,
        ``plane``, ``rotor_speed`` [rad/s], ``mirror_db`` (the response at the opposite
        frequency, per retained line [dB]), ``signal``, ``amplitude`` (and the Recording, the
        Plan and the sense).

    """
    from ..plants import make_plant
    from ..simulation import Loop, parse_event
    if whirl not in WHIRLS:
        raise ValueError(f'whirl {whirl!r}: forward or backward')
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    directions = injection_directions(plant, plane)
    options.setdefault('window_min', WINDOW_S)
    plan = stepped_sine(scenario.rate_hz(), band, amplitude, resolution, **options)
    sc = overridden(scenario, list(BASE_OVERRIDES) + list(plan.overrides)
                    + ['disturbance.injection_dof:=0'])
    loop = Loop(sc)
    speed = loop.runner.speed
    sense = sense_of(speed, whirl)
    gen = RotatingInjection(loop.disturbance.params, loop.dt, plant.ndof, directions, sense)
    loop.disturbance = loop.cores['disturbance'] = gen
    rec = loop.run(int(round(plan.duration * loop.rate_hz)),
                   [parse_event(e) for e in plan.events])
    result = evaluate_whirl(rec, plant, plan, plane, whirl, sense, band, limits,
                            min_coherence)
    result.update(rotor_speed=float(speed), amplitude=amplitude, linearity_db=None)
    return (result, rec, plan, sense) if recording else result


def evaluate_whirl(rec, plant, plan, plane, whirl, sense, band=None, limits=est.ZONE_LIMITS,
                   min_coherence=est.MIN_COHERENCE):
    """
    Estimate the directional sensitivity of a plane from a recording of a rotating injection.

    Parameters
    ----------
    rec : Recording
        ``sensor_injection`` (every DOF) and ``sensors``.
    plant : Plant
        The rig (``J^+``, ``g0``, the planes).
    plan : Plan
        The stepped sine's windows and lines.
    plane, whirl : str
        Bearing plane; ``forward`` or ``backward`` (for the result).
    sense : float
        Sign of the excitation's frequency (``sense_of``).
    band : (float, float), optional
        Reported band [Hz] (every line by default).
    limits : tuple of float
        Zone boundaries.
    min_coherence : float
        Coherence threshold of a retained line.

    Returns
    -------
    dict
        ``estimation.summarize`` of the plane plus ``whirl``, ``plane``, ``mirror_db``,
        ``signal``, ``min_coherence``.

    """
    rows = bearing_planes(plant)[plane]
    e, vi = signals(rec, None, plant)
    p_e = e @ rows[0] + 1j * (e @ rows[1])
    p_vi = vi @ rows[0] + 1j * (vi @ rows[1])
    lines = directional_lines(p_e, p_vi, plan.windows, sense)
    f, gs, coh = np.asarray(plan.frequencies), lines['gs'], lines['coherence']
    band = band or (f.min(), f.max())
    inside = (f >= band[0] * (1 - 1e-9)) & (f <= band[1] * (1 + 1e-9))
    keep = inside & (coh >= min_coherence)
    result = est.summarize(plane, f[inside], gs[inside], coh[inside], limits, min_coherence)
    result.update(whirl=whirl, plane=plane, mirror_db=est.db(lines['mirror'][keep]).tolist(),
                  signal='stepped_sine', min_coherence=min_coherence)
    return result
