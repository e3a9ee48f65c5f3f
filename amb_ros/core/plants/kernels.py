"""
Compiled maths of every rig: coil maps, the state derivative and the backup-bearing contact.

A ``Plant`` object validates its constants and builds, once, the immutable ``PlantArrays``
these kernels take; the per-sample maths then runs without the interpreter. Everything varying
at runtime (the rotor speed, the ideal-force actuator mode) is passed in explicitly, the way
python-control's ``updfcn(t, x, u, params)`` takes its parameters. Shapes: ``nd`` DOFs,
``nc`` coils, state ``x = [q (nd), qdot (nd), phi (nc)]``.
"""

from collections import namedtuple

import numba
import numpy as np
from numba import types
from numba.experimental import structref

from ..jit import inline, njit

MU0 = 4e-7 * np.pi  # permeability of free space [H/m]

RELUCTANCE = 0  # coil model: i = R(g) phi / N, F = phi^2 / (mu0 A) (Baloh et al. (5), (24))
BALL = 1        # coil model: L(x) = L + 2C/x, F = C (i/x)^2 (Tandon et al. (2)-(3))

_FIELDS = (
    'J',            # (nc, nd) gap Jacobian, g = g0 + J q [m/m or m/rad]
    'J_pinv',       # (nd, nc) least-squares DOFs from gaps
    'g0',           # (nc,) nominal gaps [m]
    'M',            # (nd, nd) mass matrix [kg or kg m^2]
    'Minv',         # (nd, nd)
    'gravity',      # (nd,) weight as a generalized force [N or N m]
    'gyro',         # (nd, nd) gyroscopic matrix per unit rotor speed [kg m^2]
    'R',            # (nc,) coil resistances [Ohm]
    'contact_a',    # (ncon, nd) backup-bearing constraints a.q >= lim (unique rows)
    'contact_lim',  # (ncon,) [m]
    'coil',         # (11, nc) the per-coil rows G0 ... SAT_GAP below, one table for the maps
    'model',        # (5,) MODEL, B_SAT, BALL_L, BALL_C, UNIDIRECTIONAL as floats
    'unidirectional',  # amplifier passes no negative current (flux stays >= 0)
    'touchdown',    # the backup bearing stops the rotor
    'restitution',  # coefficient of restitution of a touchdown (0 = plastic)
)


if numba.config.DISABLE_JIT:  # interpreted: a plain record with the same attributes
    PlantArrays = namedtuple('PlantArrays', _FIELDS)
else:
    @structref.register
    class PlantArraysType(types.StructRef):
        """numba type of ``PlantArrays``."""

        def preprocess_fields(self, fields):
            return tuple((name, types.unliteral(typ)) for name, typ in fields)

    class PlantArrays(structref.StructRefProxy):
        """
        The immutable arrays and constants of one rig, passed to every kernel by reference.

        A numba StructRef rather than a tuple: a tuple of ~20 arrays is passed to each
        kernel call as ~150 machine words, which made every call site cost ~100 ns.
        """

        def __new__(cls, **values):
            self = _new_plant_arrays(*(values[f] for f in _FIELDS))
            self.values = values  # the same objects, for attribute access from Python
            return self

        def __getattr__(self, name):
            try:
                return self.__dict__['values'][name]
            except KeyError:
                raise AttributeError(name) from None

    structref.define_proxy(PlantArrays, PlantArraysType, list(_FIELDS))

    @njit
    def _new_plant_arrays(*values):
        """
        Build a ``PlantArrays`` in compiled code, from the on-disk cache.

        numba's own ``StructRefProxy.__new__`` compiles an uncached constructor in every
        process: 0.5-0.8 s of type inference and code generation at each start.
        """
        return PlantArrays(*values)


def contact_rows(J, g0, gap_min, gap_max):
    """
    Return the unique backup-bearing constraints ``a . q >= lim`` of the gap limits.

    Each coil gives ``g >= gap_min`` and ``g <= gap_max``; the upper limit of a coil is often
    the lower limit of the opposite one (same row, same limit), so duplicates are dropped to
    keep the contact problem regular.

    Returns
    -------
    a : ndarray, shape (ncon, nd)
    lim : ndarray, shape (ncon,)
        [m]

    """
    nc, nd = J.shape
    # candidates in coil order: g >= gap_min (row J[c]), then g <= gap_max (row -J[c])
    a = np.stack((J, -J), axis=1).reshape(2 * nc, nd).astype(float)
    lim = np.stack((gap_min - g0, g0 - gap_max), axis=1).reshape(2 * nc).astype(float)
    scale = np.abs(a).max(axis=1)
    same = ((np.abs(lim[:, None] - lim[None, :]) <= 1e-12)
            & (np.abs(a[:, None, :] - a[None, :, :]).max(axis=2) <= 1e-12 * scale[:, None]))
    earlier = np.tril(same, k=-1) & (scale > 0.0)[None, :]  # an earlier row says the same
    keep = (scale > 0.0) & ~earlier.any(axis=1)
    return a[keep].reshape(-1, nd), lim[keep]


# -- coil maps -----------------------------------------------------------------------------
# The formulas take scalars only: numba counts references on every array passed to a call
# (and on every StructRef field read), an atomic operation each, which made the right-hand
# side ten times slower than its arithmetic. The per-coil constants sit in one table
# ``PlantArrays.coil`` (rows below) and the model constants in ``PlantArrays.model``.
G0, GAP_STOP, R_COIL, N_TURNS, INV_N, AREA, INV_AREA, INV_MU0_N, INV_MU0_AREA, G_IRON, \
    SAT_GAP = range(11)                      # rows of PlantArrays.coil, each (nc,)
MODEL, B_SAT, BALL_L, BALL_C, UNIDIRECTIONAL = range(5)  # entries of PlantArrays.model


@njit
def reluctance_current(phi, g, inv_area, g_iron, inv_mu0_n, b_sat, sat_gap):
    """
    Return the current [A] of a reluctance magnet (Ampere's law, Baloh et al. Sec. 2).

    ``i = (2 g + g_iron) B / (mu0 N)`` with ``B = phi / A`` [T], flux ``phi`` [Wb], gap ``g``
    [m], plus the MMF of saturated iron with ``b_sat`` > 0 (``saturation_mmf``).
    """
    b = phi * inv_area
    mmf = (2.0 * g + g_iron) * b
    if b_sat > 0.0:
        mmf += saturation_mmf(b, b_sat, sat_gap)
    return mmf * inv_mu0_n


@njit
def saturation_mmf(b, b_sat, sat_gap):
    """
    Extra MMF of saturated iron, as B times a length [T m] at flux density ``b`` [T].

    ``sat_gap w ln(1 + exp((|B| - B_sat) / w))`` (knee ``w = 0.05 B_sat``): nil below B_sat,
    beyond it the saturated iron acts as the extra gap ``sat_gap`` [m] (relative permeability
    falling to 1), so the current needed for more flux rises steeply but finitely.
    """
    w = 0.05 * b_sat
    return sat_gap * np.sign(b) * w * np.logaddexp(0.0, (abs(b) - b_sat) / w)


@njit
def ball_inductance(x, ball_l, ball_c):
    """``L(x) = L + 2 C / x`` [H] of the maglev ball at position ``x`` [m] (Tandon et al. (3))."""
    return ball_l + 2.0 * ball_c / x


@njit
def current_of(coil, model, c, g, phi):
    """Return the current of coil ``c`` [A] at gap ``g`` [m], flux ``phi`` [Wb]."""
    if model[MODEL] == BALL:
        return coil[N_TURNS, c] * phi / ball_inductance(g, model[BALL_L], model[BALL_C])
    return reluctance_current(phi, g, coil[INV_AREA, c], coil[G_IRON, c], coil[INV_MU0_N, c],
                              model[B_SAT], coil[SAT_GAP, c])


@njit
def flux_of(coil, model, c, g, i):
    """Flux of coil ``c`` [Wb] from gap [m] and current [A], unsaturated (Baloh et al. (24))."""
    if model[MODEL] == BALL:
        return ball_inductance(g, model[BALL_L], model[BALL_C]) * i * coil[INV_N, c]
    return MU0 * coil[AREA, c] * coil[N_TURNS, c] * i / (2.0 * g + coil[G_IRON, c])


@njit
def force_of(coil, model, c, g, phi):
    """
    Attractive force of coil ``c`` [N] (>= 0: a magnet only pulls).

    Reluctance: ``F = phi^2 / (mu0 A)`` (Baloh et al. (5)); ball: ``F = C (i / x)^2``
    (Tandon et al. (2)).
    """
    if model[MODEL] == BALL:
        i = current_of(coil, model, c, g, phi)
        return model[BALL_C] * (i / g) ** 2
    return phi * phi * coil[INV_MU0_AREA, c]


@njit
def inductance_of(coil, model, c, g):
    """Small-signal inductance of coil ``c`` [H]: ``N^2 / R(g)`` or ``L + 2C/x``."""
    if model[MODEL] == BALL:
        return ball_inductance(g, model[BALL_L], model[BALL_C])
    return MU0 * coil[AREA, c] * coil[N_TURNS, c] ** 2 / (2.0 * g + coil[G_IRON, c])


@njit
def coil_current(pa, c, g, phi):
    """``current_of`` for the rig ``pa`` [A]."""
    return current_of(pa.coil, pa.model, c, g, phi)


@njit
def coil_flux(pa, c, g, i):
    """``flux_of`` for the rig ``pa`` [Wb]."""
    return flux_of(pa.coil, pa.model, c, g, i)


@njit
def coil_force(pa, c, g, phi):
    """``force_of`` for the rig ``pa`` [N]."""
    return force_of(pa.coil, pa.model, c, g, phi)


@njit
def coil_inductance(pa, c, g):
    """``inductance_of`` for the rig ``pa`` [H]."""
    return inductance_of(pa.coil, pa.model, c, g)


@njit
def gap(pa, c, q):
    """Air gap of coil ``c`` [m], ``g = g0 + J q`` (``q`` may be the whole state)."""
    J = pa.J  # a StructRef field read is reference-counted: read once
    g = pa.g0[c]
    for j in range(J.shape[1]):
        g += J[c, j] * q[j]
    return g


@inline
def dofs_from_gaps(pa, gaps, out):
    """Least-squares DOF positions from gaps, ``J^+ (g - g0)``, into ``out`` (nd,)."""
    J_pinv, g0 = pa.J_pinv, pa.g0  # each field read is reference-counted: read once
    for j in range(out.size):
        s = 0.0
        for c in range(gaps.size):
            s += J_pinv[j, c] * (gaps[c] - g0[c])
        out[j] = s


@inline
def dof_rates(pa, rates, out):
    """DOF velocities from gap rates, ``J^+ gdot``, into ``out`` (nd,)."""
    J_pinv = pa.J_pinv
    for j in range(out.size):
        s = 0.0
        for c in range(rates.size):
            s += J_pinv[j, c] * rates[c]
        out[j] = s


@inline
def generalized_force(pa, forces, out):
    """Generalized magnetic force ``-J^T F`` [N or N m] into ``out`` (nd,)."""
    J = pa.J
    for j in range(out.size):
        s = 0.0
        for c in range(forces.size):
            s -= J[c, j] * forces[c]
        out[j] = s


# -- dynamics ------------------------------------------------------------------------------
@njit
def rhs(pa, speed, frozen, x, v, d, out, work):
    """
    State derivative ``f(x, v, d)`` into ``out`` (nx,) (``rhs_of`` for the rig ``pa``).

    Parameters
    ----------
    pa : PlantArrays
        The rig.
    speed : float
        Rotor speed [rad/s] (operating point).
    frozen : bool
        Ideal-force actuator: the fluxes (hence forces) are held.
    x : ndarray, shape (nx,)
        State.
    v : ndarray, shape (nc,)
        Coil voltages [V].
    d : ndarray, shape (nd,)
        Generalized disturbance [N or N m].
    out : ndarray, shape (nx,)
        The derivative.
    work : ndarray, shape (>= nd,)
        Scratch.

    """
    rhs_of(pa.J, pa.Minv, pa.gravity, pa.gyro, pa.coil, pa.model, speed, frozen, x, v, d,
           out, work)


@inline
def rhs_of(J, Minv, gravity, gyro, coil, model, speed, frozen, x, v, d, out, work):
    """
    State derivative from the rig's arrays passed one by one (``rhs`` takes them out of ``pa``).

    Mechanics ``M qdd = d + gravity + speed * gyro qd - J^T F``; Faraday's law per coil
    ``N dphi/dt = v - R i`` (Baloh et al. (3)). The field is evaluated with the gap held at the
    stop (an RK4 stage may pass it), and with a unidirectional amplifier with the flux clamped
    at zero: its diodes block negative current, so a stage flux below zero carries neither
    current nor force and the flux stops there. The coil maps are written out per model here
    (scalar calls only; see the note above ``reluctance_current``).
    """
    nd = d.size
    nc = v.size
    ball = model[MODEL] == BALL
    one_way = model[UNIDIRECTIONAL] > 0.0
    b_sat, ball_l, ball_c = model[B_SAT], model[BALL_L], model[BALL_C]
    for j in range(nd):
        out[j] = x[nd + j]
        s = d[j] + gravity[j]
        if speed != 0.0:
            for k in range(nd):
                s += speed * gyro[j, k] * x[nd + k]
        work[j] = s
    for c in range(nc):
        g = coil[G0, c]
        for j in range(nd):
            g += J[c, j] * x[j]
        g = max(g, coil[GAP_STOP, c])
        phi = x[2 * nd + c]
        if one_way and phi < 0.0:
            phi = 0.0
        i = 0.0
        if ball:
            i = coil[N_TURNS, c] * phi / ball_inductance(g, ball_l, ball_c)  # Tandon (3)
            f = ball_c * (i / g) ** 2                                        # Tandon (2)
        else:
            f = phi * phi * coil[INV_MU0_AREA, c]                            # Baloh (5)
        for j in range(nd):
            work[j] -= J[c, j] * f
        if frozen:  # ideal force actuator: the flux is held, its current is not needed
            out[2 * nd + c] = 0.0
            continue
        if not ball:
            i = reluctance_current(phi, g, coil[INV_AREA, c], coil[G_IRON, c],
                                   coil[INV_MU0_N, c], b_sat, coil[SAT_GAP, c])
        phid = (v[c] - coil[R_COIL, c] * i) * coil[INV_N, c]                 # Baloh (3)
        if one_way and phi <= 0.0 and phid < 0.0:
            phid = 0.0
        out[2 * nd + c] = phid
    for j in range(nd):
        s = 0.0
        for k in range(nd):
            s += Minv[j, k] * work[k]
        out[nd + j] = s


@njit
def _solve_small(a, b, n):
    """Solve ``a[:n, :n] y = b[:n]`` in place by Gaussian elimination with pivoting."""
    for col in range(n):
        piv = col
        for r in range(col + 1, n):
            if abs(a[r, col]) > abs(a[piv, col]):
                piv = r
        if piv != col:
            for k in range(n):
                a[col, k], a[piv, k] = a[piv, k], a[col, k]
            b[col], b[piv] = b[piv], b[col]
        for r in range(col + 1, n):
            m = a[r, col] / a[col, col]
            for k in range(col, n):
                a[r, k] -= m * a[col, k]
            b[r] -= m * b[col]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for k in range(r + 1, n):
            s -= a[r, k] * b[k]
        b[r] = s / a[r, r]


@njit
def _project(pa, y, target, active, rows_out, n_active):
    """
    Minimal change of ``y`` in the mass-matrix metric that meets ``a_i . y = target_i``.

    ``y += M^-1 A^T mu`` with ``(A M^-1 A^T) mu = target - A y`` over the ``n_active`` rows
    listed in ``active``; the multipliers are returned in ``rows_out`` (>= 0 pushes outwards).
    """
    a = pa.contact_a
    nd = y.size
    gram = np.empty((n_active, n_active))
    rhs_ = np.empty(n_active)
    for i in range(n_active):
        ri = active[i]
        s = target[ri]
        for j in range(nd):
            s -= a[ri, j] * y[j]
        rhs_[i] = s
        for k in range(n_active):
            rk = active[k]
            g = 0.0
            for j in range(nd):
                for m in range(nd):
                    g += a[ri, j] * pa.Minv[j, m] * a[rk, m]
            gram[i, k] = g
    _solve_small(gram, rhs_, n_active)
    for i in range(n_active):
        rows_out[i] = rhs_[i]
        ri = active[i]
        for j in range(nd):
            for m in range(nd):
                y[j] += pa.Minv[j, m] * a[ri, m] * rhs_[i]


@njit
def _contact_solve(pa, y, target, candidate):
    """
    Active-set solution of ``a_i . y >= target_i`` (rows with ``candidate``) in the M metric.

    Rows are added while violated and dropped while their multiplier is negative (the
    contact would pull), a few passes of the classic active-set method on at most ``ncon``
    rows. ``y`` (nd,) is changed in place.
    """
    a = pa.contact_a
    ncon = a.shape[0]
    nd = y.size
    active = np.zeros(ncon, dtype=np.int64)
    mu = np.zeros(ncon)
    base = y.copy()
    chosen = np.zeros(ncon, dtype=np.bool_)
    for _ in range(2 * ncon + 2):
        # Most violated candidate row not yet chosen, measured on the present y.
        worst, k_worst = -1e-15, -1
        for i in range(ncon):
            if not candidate[i] or chosen[i]:
                continue
            s = -target[i]
            for j in range(nd):
                s += a[i, j] * y[j]
            norm = 0.0
            for j in range(nd):
                norm += a[i, j] * a[i, j]
            s /= np.sqrt(norm)
            if s < worst:
                worst, k_worst = s, i
        if k_worst < 0:
            return
        chosen[k_worst] = True
        while True:
            n = 0
            for i in range(ncon):
                if chosen[i]:
                    active[n] = i
                    n += 1
            for j in range(nd):
                y[j] = base[j]
            _project(pa, y, target, active, mu, n)
            drop = -1
            for i in range(n):
                if mu[i] < 0.0 and (drop < 0 or mu[i] < mu[drop]):
                    drop = i
            if drop < 0 or n == 1:
                break
            chosen[active[drop]] = False


@njit
def constrain(pa, x):
    """
    Apply the backup bearing and the unidirectional amplifier to ``x`` in place.

    Touchdown is an impact in the mass-matrix metric: the position is projected onto the
    admissible set (``a . q >= lim`` for every gap limit) by the smallest change in
    ``(dq)^T M dq``, and the velocity along the contact normals is removed (restitution e:
    reversed by e) by the impulse that changes the kinetic energy least, ``qd += M^-1 A^T
    lambda`` with ``A qd+ = -e A qd-`` on the approaching contacts. With e <= 1 the kinetic
    energy cannot rise, and several contacts at once (a flat drop onto both bearings) are
    solved together, so a symmetric landing stays symmetric.

    Returns
    -------
    bool
        True when a limit was active.

    """
    if pa.unidirectional:
        clamp_flux(x, pa.M.shape[0])
    if pa.touchdown and in_contact(pa.contact_a, pa.contact_lim, x):
        touchdown(pa, x)
        return True
    return False


@njit
def clamp_flux(x, nd):
    """Stop a unidirectional amplifier's flux at zero (``x`` of ``nd`` DOFs, in place)."""
    for i in range(2 * nd, x.size):
        if x[i] < 0.0:
            x[i] = 0.0


@njit
def in_contact(contact_a, contact_lim, x):
    """Whether any gap limit ``a . q >= lim`` is violated (no contact allocates nothing)."""
    for i in range(contact_a.shape[0]):
        s = 0.0
        for j in range(contact_a.shape[1]):
            s += contact_a[i, j] * x[j]
        if s < contact_lim[i]:
            return True
    return False


@njit
def touchdown(pa, x):
    """Apply the impact of ``constrain`` in place on ``x``: projection, then the impulse."""
    nd = pa.M.shape[0]
    a = pa.contact_a
    ncon = a.shape[0]
    # Every row is a candidate, not only the violated ones: the projection onto one stop can
    # push the rotor through another (M couples the translation and the tilt), and
    # _contact_solve adds the rows as they become violated.
    q = x[:nd].copy()
    _contact_solve(pa, q, pa.contact_lim, np.ones(ncon, dtype=np.bool_))
    x[:nd] = q
    # Contacts now closed (at the limit within rounding): the approaching ones get the impulse,
    # and none may approach after it (the impulse at one stop can drive the rotor into a stop
    # it rests on, which then takes its share).
    touching = np.zeros(ncon, dtype=np.bool_)
    target = np.zeros(ncon)
    qd = x[nd:2 * nd].copy()
    any_touch = False
    for i in range(ncon):
        s = -pa.contact_lim[i]
        rate = 0.0
        for j in range(nd):
            s += a[i, j] * q[j]
            rate += a[i, j] * qd[j]
        if s <= 1e-12 * (1.0 + abs(pa.contact_lim[i])):
            touching[i] = True
            if rate < 0.0:
                target[i] = -pa.restitution * rate
                any_touch = True
    if any_touch:
        _contact_solve(pa, qd, target, touching)
        x[nd:2 * nd] = qd


# -- the coil maps over every coil (for the Python API and the design steps) ---------------
@njit
def currents(pa, g, phi, out):
    """Coil currents [A] of gaps ``g`` [m] and fluxes ``phi`` [Wb] into ``out`` (nc,)."""
    for c in range(out.size):
        out[c] = coil_current(pa, c, g[c], phi[c])


@njit
def fluxes(pa, g, i, out):
    """Coil fluxes [Wb] of gaps [m] and currents [A] into ``out`` (nc,)."""
    for c in range(out.size):
        out[c] = coil_flux(pa, c, g[c], i[c])


@njit
def forces(pa, g, phi, out):
    """Coil forces [N] of gaps [m] and fluxes [Wb] into ``out`` (nc,)."""
    for c in range(out.size):
        out[c] = coil_force(pa, c, g[c], phi[c])


@njit
def inductances(pa, g, unused, out):
    """Coil inductances [H] at gaps [m] into ``out`` (nc,)."""
    for c in range(out.size):
        out[c] = coil_inductance(pa, c, g[c])
