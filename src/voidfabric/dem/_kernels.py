"""Compiled kernels of the engine: the step loop, pair forces, the integrator.

Everything here works on plain arrays (SI units). Conventions used throughout:

* pair k joins particles ``i`` and ``j`` with integer image shift ``n`` in the
  *reduced* cell ``Hr``: the branch vector is ``l = x[j] + Hr @ n - x[i]`` (from i to j),
  the unit normal ``n = l / |l|`` and the tangent ``t = (-n_y, n_x)``.
* ``spring[k]`` is the tangential (Mindlin) spring of the pair as a scalar along ``t``: the
  tangential force on j from i. In 2D the contact plane has one direction, so storing the spring
  along ``t`` rotates it rigidly with the contact normal (magnitude kept), exactly.
* ``pairs[k] = (i, j, n0, n1)`` (int32). The pair's results go to its two slots
  ``slot[k] = (si, sj)`` of the incidence array ``slots`` (force x, force y, torque per slot):
  ``slots[sj]`` is the force on j from i and j's torque, ``slots[si]`` the opposite force and i's
  torque. Particle p's slots are the contiguous range ``slot_ptr[p] .. slot_ptr[p+1]``, in
  increasing pair order, so the gather of net forces reads contiguous memory in a fixed order.
  The serial kernels (one thread) also sum each slot's value into ``net`` as the pair is
  computed (pairs in increasing order: the same additions in the same order, the same bits)
  and skip the gather.
* ``u`` is the *fluctuating* velocity: the particle velocity is ``u + L x``.
* Memory layout (what the hot loops read): one record of 8 floats per particle,
  ``prt[p] = (x, y, u_x, u_y, omega, R, 1/m, 1/I)`` (columns ``PRT_*``), so a pair's two
  particles cost two row addresses instead of one per array; per pair the unsigned integers
  ``pint[k] = (i, j, si, sj)`` and the floats ``pflt[k] = (n0, n1, R*, 0)``. Indices are
  unsigned (``np.uint32`` arrays, ``np.uint64`` loop counters): numba then emits no
  negative-index wrap-around per array access (measured ~17 % of the pair pass).

Determinism: pair work is split in fixed chunks (``pair_chunks``) and particle work in fixed
chunks (``particle_chunks``) that depend only on the state, never on the thread count; each
chunk is computed serially and chunk partial sums are combined serially in chunk order.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .._jit import copy_function as _copy_function

# indices into the parameter vector ``par``
(PAR_DT, PAR_E_STAR, PAR_G_STAR, PAR_FRICTION, PAR_LOCAL_DAMPING, PAR_VISCOUS_DAMPING,
 PAR_SKIN, PAR_MAX_DIAMETER, PAR_THICKNESS) = range(9)
N_PAR = 9
# indices into the accumulator vector ``acc``
(ACC_TIME, ACC_WORK, ACC_FRICTION, ACC_VISCOUS, ACC_LOCAL, ACC_SXX, ACC_SXY, ACC_SYX, ACC_SYY,
 ACC_STEP, ACC_LXX, ACC_LXY, ACC_LYX, ACC_LYY, ACC_DT_LAST) = range(15)
N_ACC = 15
# status codes returned by run_steps
DONE, NEED_REBUILD, STOPPED = 0, 1, 2
# columns of the chunk scratch arrays
N_PAIR_SUMS = 6  # pair chunks: Sxx Sxy Syx Syy e_fric e_visc
N_PARTICLE_SUMS = 3  # particle chunks: e_local work_kinetic max_disp2
# columns of the per-particle record ``prt`` and of the per-pair arrays
PRT_X, PRT_Y, PRT_UX, PRT_UY, PRT_W, PRT_RAD, PRT_INV_M, PRT_INV_I = range(8)
N_PRT = 8
PINT_I, PINT_J, PINT_SI, PINT_SJ = range(4)
PFLT_N0, PFLT_N1, PFLT_RSTAR = range(3)
N_PFLT = 4
U1 = np.uint64(1)
# pair kernel: FMA contraction and reassociation, no approximate functions, so results stay
# deterministic for a given build and exact to rounding
FASTMATH = {"nnan", "ninf", "nsz", "contract", "reassoc"}


class ParticleArrays(NamedTuple):
    """The per-particle arrays of the step loop (read and written in place)."""

    prt: np.ndarray
    """(n, N_PRT) float: the particle record (columns ``PRT_*``; m, m/s, rad/s, 1/kg, ...)."""
    mass: np.ndarray
    """(n,) float: masses (kg)."""
    x_ref: np.ndarray
    """(n, 2) float: positions at the last neighbour-list build (m), for the skin test."""
    net: np.ndarray
    """(n, 3) float scratch: net force (N) and torque (N m) per particle."""
    slot_ptr: np.ndarray
    """(n + 1,) uint64: particle p's incidence slots are ``slot_ptr[p] .. slot_ptr[p + 1]``."""


class PairArrays(NamedTuple):
    """The per-pair arrays of the step loop (see the module docstring)."""

    pint: np.ndarray
    """(p, 4) uint32: ``(i, j, si, sj)`` (columns ``PINT_*``)."""
    pflt: np.ndarray
    """(p, N_PFLT) float: image shift ``(n0, n1)`` and ``R*`` (m) (columns ``PFLT_*``)."""
    spring: np.ndarray
    """(p,) float: tangential spring force along the contact tangent (N)."""
    slots: np.ndarray
    """(2 p, 3) float: per-slot force (N) and torque (N m)."""


class CellArrays(NamedTuple):
    """The cell's matrices (2 x 2 float each)."""

    h: np.ndarray
    """Cell matrix H, columns the cell vectors (m); advanced in place."""
    flip: np.ndarray
    """Integer basis change (as floats) from H to the reduced cell ``Hr = H @ flip``."""
    h_ref_inv: np.ndarray
    """Inverse of H at the last neighbour-list build (1/m)."""
    grad: np.ndarray
    """Velocity gradient L (1/s); the servo writes its diagonal."""


class StepControl(NamedTuple):
    """Parameters, servo, stop test and accumulators (float vectors)."""

    par: np.ndarray
    """(N_PAR,): parameters (indices ``PAR_*``; SI units)."""
    servo: np.ndarray
    """(5,): ``(on, sigma_xx target (Pa), sigma_yy target (Pa), gain, max rate (1/s))``."""
    stop: np.ndarray
    """(3,): ``(on, tau threshold (Pa), direction +1 | -1)``."""
    acc: np.ndarray
    """(N_ACC,): accumulators (indices ``ACC_*``: time, energies, contact sum, ...)."""


class ChunkArrays(NamedTuple):
    """The fixed chunking of the work and the chunks' partial sums."""

    pair_chunks: np.ndarray
    """(m + 1,) int64: pair chunk c is ``pair_chunks[c] .. pair_chunks[c + 1]``."""
    particle_chunks: np.ndarray
    """(q + 1,) int64: the particle chunks, the same way."""
    pair_sums: np.ndarray
    """(m, N_PAIR_SUMS) float scratch."""
    particle_sums: np.ndarray
    """(q, N_PARTICLE_SUMS) float scratch."""


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _pair_chunk(c, pair_chunks, pair_sums, prt, net, pint, pflt, spring, slots, accumulate,
                write_slots, h00, h01, h10, h11, l00, l01, l10, l11, dt_incr, e_star, g_star,
                mu, beta):
    """Forces of the pairs of chunk ``c``; partial sums into ``pair_sums[c]``.

    ``h..`` is the reduced cell (m), ``l..`` the velocity gradient (1/s), ``dt_incr`` the
    spring increment's time step (s), ``e_star`` and ``g_star`` the contact moduli (Pa), ``mu``
    the friction coefficient and ``beta`` the viscous damping ratio.

    Pairs out of contact get exactly zero force and a zero spring. With ``accumulate`` (serial
    use only: chunks must run in order) the slot values are added to ``net``
    (:func:`_add3`), which must hold zeros before the first chunk, and written to ``slots``
    only with ``write_slots``; without ``accumulate`` they are always written.
    """
    sxx = 0.0
    sxy = 0.0
    syx = 0.0
    syy = 0.0
    efric = 0.0
    evisc = 0.0
    c43e = (4.0 / 3.0) * e_star
    c8g = 8.0 * g_star
    for k in range(np.uint64(pair_chunks[c]), np.uint64(pair_chunks[c + 1])):
        i = pint[k, PINT_I]
        j = pint[k, PINT_J]
        si = pint[k, PINT_SI]
        sj = pint[k, PINT_SJ]
        n0 = pflt[k, PFLT_N0]
        n1 = pflt[k, PFLT_N1]
        lx = prt[j, PRT_X] + h00 * n0 + h01 * n1 - prt[i, PRT_X]
        ly = prt[j, PRT_Y] + h10 * n0 + h11 * n1 - prt[i, PRT_Y]
        d2 = lx * lx + ly * ly
        ri = prt[i, PRT_RAD]
        rj = prt[j, PRT_RAD]
        rs = ri + rj
        if d2 >= rs * rs:
            spring[k] = 0.0
            if accumulate and not write_slots:
                continue
            slots[si, 0] = 0.0
            slots[si, 1] = 0.0
            slots[si, 2] = 0.0
            slots[sj, 0] = 0.0
            slots[sj, 1] = 0.0
            slots[sj, 2] = 0.0
            continue
        # three divider operations per contact: sqrt(d2), 1/d and sqrt(R* delta)
        d = math.sqrt(d2)
        invd = 1.0 / d
        nx = lx * invd
        ny = ly * invd
        delta = rs - d
        s = math.sqrt(pflt[k, PFLT_RSTAR] * delta)  # sqrt(R* delta)
        fn = c43e * delta * s
        kt = c8g * s
        ai = ri - 0.5 * delta
        aj = rj - 0.5 * delta
        # velocity of j's contact point relative to i's (image mean field L (x_j + H n))
        vx = prt[j, PRT_UX] - prt[i, PRT_UX] + l00 * lx + l01 * ly
        vy = prt[j, PRT_UY] - prt[i, PRT_UY] + l10 * lx + l11 * ly
        vt = -vx * ny + vy * nx - (prt[i, PRT_W] * ai + prt[j, PRT_W] * aj)
        f_t = spring[k] - kt * vt * dt_incr
        fcap = mu * fn
        af = abs(f_t)
        sliding = af > fcap
        if sliding:
            efric += (af - fcap) * fcap / kt
            f_t = math.copysign(fcap, f_t)
        spring[k] = f_t
        fnt = fn
        ftt = f_t
        if beta > 0.0:
            meff = 1.0 / (prt[i, PRT_INV_M] + prt[j, PRT_INV_M])
            vn = vx * nx + vy * ny
            fnt = max(fn - 2.0 * beta * math.sqrt(meff * 2.0 * e_star * s) * vn, 0.0)
            evisc -= (fnt - fn) * vn * dt_incr
            fd = -2.0 * beta * math.sqrt(meff * kt) * vt
            if sliding:
                fd = 0.0
            ftt = f_t + fd
            evisc -= fd * vt * dt_incr
        fx = fnt * nx - ftt * ny
        fy = fnt * ny + ftt * nx
        ti = -ai * ftt
        tj = -aj * ftt
        if write_slots or not accumulate:
            slots[si, 0] = -fx
            slots[si, 1] = -fy
            slots[si, 2] = ti
            slots[sj, 0] = fx
            slots[sj, 1] = fy
            slots[sj, 2] = tj
        if accumulate:
            _add3(net, i, -fx, -fy, ti)
            _add3(net, j, fx, fy, tj)
        sxx += fx * lx
        sxy += fx * ly
        syx += fy * lx
        syy += fy * ly
    pair_sums[c, 0] = sxx
    pair_sums[c, 1] = sxy
    pair_sums[c, 2] = syx
    pair_sums[c, 3] = syy
    pair_sums[c, 4] = efric
    pair_sums[c, 5] = evisc


@njit(cache=True, fastmath=False)
def _add3(net, p, a, b, c):
    """``net[p] += (a, b, c)``: strict IEEE additions (compiled without fastmath, so never
    reassociated or fused with the products that made a, b, c): the same additions as the
    gather of the slots in :func:`_integrate_chunk`."""
    net[p, 0] = net[p, 0] + a
    net[p, 1] = net[p, 1] + b
    net[p, 2] = net[p, 2] + c


@njit(cache=True, fastmath=False)  # fastmath vectorises the short gather loops: slower
def _integrate_chunk(c, particle_chunks, particle_sums, prt, mass, x_ref, net, slot_ptr, slots,
                     gather, dt, alpha, l00, l01, l10, l11, f00, f01, f10, f11):
    """Leapfrog update of the particles of chunk ``c``; partial sums into
    ``particle_sums[c]``. ``dt`` is the step (s), ``alpha`` the local damping, ``l..`` the
    velocity gradient (1/s) and ``f..`` the deformation since the last neighbour-list build.

    With ``gather``, first the gather of the particle's incidence slots into ``net`` (net
    force and torque; a separate pass, measured faster than one fused loop); without, ``net``
    already holds them (the serial kernels sum them during the pair pass). ``net`` is left
    at zero for that sum.
    """
    b0 = np.uint64(particle_chunks[c])
    b1 = np.uint64(particle_chunks[c + 1])
    if gather:
        for i in range(b0, b1):
            fx = 0.0
            fy = 0.0
            tq = 0.0
            for q in range(slot_ptr[i], slot_ptr[i + U1]):
                fx += slots[q, 0]
                fy += slots[q, 1]
                tq += slots[q, 2]
            net[i, 0] = fx
            net[i, 1] = fy
            net[i, 2] = tq
    eloc = 0.0
    wkin = 0.0
    md2 = 0.0
    for i in range(b0, b1):
        fx = net[i, 0]
        fy = net[i, 1]
        tq = net[i, 2]
        net[i, 0] = 0.0
        net[i, 1] = 0.0
        net[i, 2] = 0.0
        ux = prt[i, PRT_UX]
        uy = prt[i, PRT_UY]
        wi = prt[i, PRT_W]
        dfx = 0.0
        dfy = 0.0
        dtq = 0.0
        if alpha > 0.0:
            dfx = -alpha * abs(fx) * np.sign(ux)
            dfy = -alpha * abs(fy) * np.sign(uy)
            dtq = -alpha * abs(tq) * np.sign(wi)
        im = prt[i, PRT_INV_M]
        aux = l00 * ux + l01 * uy
        auy = l10 * ux + l11 * uy
        nux = ux + dt * ((fx + dfx) * im - aux)
        nuy = uy + dt * ((fy + dfy) * im - auy)
        nw = wi + dt * (tq + dtq) * prt[i, PRT_INV_I]
        mx = 0.5 * (ux + nux)
        my = 0.5 * (uy + nuy)
        if alpha > 0.0:
            eloc -= dt * (dfx * mx + dfy * my + dtq * 0.5 * (wi + nw))
        wkin -= dt * mass[i] * (mx * aux + my * auy)
        px = prt[i, PRT_X]
        py = prt[i, PRT_Y]
        qx = px + dt * (nux + l00 * px + l01 * py)
        qy = py + dt * (nuy + l10 * px + l11 * py)
        prt[i, PRT_X] = qx
        prt[i, PRT_Y] = qy
        prt[i, PRT_UX] = nux
        prt[i, PRT_UY] = nuy
        prt[i, PRT_W] = nw
        ddx = qx - (f00 * x_ref[i, 0] + f01 * x_ref[i, 1])
        ddy = qy - (f10 * x_ref[i, 0] + f11 * x_ref[i, 1])
        d2 = ddx * ddx + ddy * ddy
        if d2 > md2:
            md2 = d2
    particle_sums[c, 0] = eloc
    particle_sums[c, 1] = wkin
    particle_sums[c, 2] = md2


@njit(cache=True)
def sigma_min_2x2(a00, a01, a10, a11):
    """Smallest singular value of a 2x2 matrix."""
    s1 = a00 * a00 + a01 * a01 + a10 * a10 + a11 * a11
    det = abs(a00 * a11 - a01 * a10)
    disc = s1 * s1 - 4.0 * det * det
    if disc < 0.0:
        disc = 0.0
    lo = 0.5 * (s1 - math.sqrt(disc))
    if lo < 0.0:
        lo = 0.0
    return math.sqrt(lo)


def _compute_forces(particles, pairs, hr, grad, dt_incr, par, chunks):
    """One force evaluation (no integration) in the reduced cell ``hr`` (2 x 2, m); returns
    the contact sum S = sum f (x) l (N m).

    ``dt_incr`` scales the tangential spring increment (s; 0 for a pure evaluation).
    """
    pair_chunks = chunks.pair_chunks
    pair_sums = chunks.pair_sums
    n_pair_chunks = pair_chunks.shape[0] - 1
    prt = particles.prt
    net = particles.net
    pint = pairs.pint
    pflt = pairs.pflt
    spring = pairs.spring
    slots = pairs.slots
    for c in prange(n_pair_chunks):
        _pair_chunk(c, pair_chunks, pair_sums, prt, net, pint, pflt, spring, slots, False, True,
                    hr[0, 0], hr[0, 1], hr[1, 0], hr[1, 1],
                    grad[0, 0], grad[0, 1], grad[1, 0], grad[1, 1],
                    dt_incr, par[PAR_E_STAR], par[PAR_G_STAR], par[PAR_FRICTION],
                    par[PAR_VISCOUS_DAMPING])
    s = np.zeros(4)
    for c in range(n_pair_chunks):
        for q in range(4):
            s[q] += pair_sums[c, q]
    return s


def _run_steps(nsteps, phase, fused, particles, pairs, cell, control, chunks):
    """Advance up to ``nsteps`` leapfrog steps; returns ``(steps_done, status)``.

    The state travels as the records :class:`ParticleArrays`, :class:`PairArrays`,
    :class:`CellArrays`, :class:`StepControl` and :class:`ChunkArrays`, updated in place.
    The per-chunk kernels take the arrays and scalars one by one: the records passed on into
    them measured slower in the pair pass.

    ``fused`` (serial kernel only): the pair pass also sums the net forces, so the integration
    gathers the slots only in the first step of the call (same bits either way).

    Order of work in one step (forces are always those of the current positions):

    1. gather the pair forces into net forces and torques per particle; Cundall local damping
       on the fluctuating velocity; ``u += dt (F/m - L u)`` (the SLLOD term keeps the
       fluctuating-velocity equations objective and the energy balance exact),
       ``omega += dt T / I``; ``x += dt (u + L x)``; ``H += dt L H``.
    2. if the Verlet-skin criterion fails, return ``NEED_REBUILD`` with the step half done;
       the caller rebuilds the list and calls again with ``phase = 1``.
    3. pair forces at the new positions, the spring increment ``-k_t v_t dt``;
       contact stress; work on the cell (trapezoid in the contact stress, exact discrete
       SLLOD term for the kinetic part); time and step counters.
    4. stress servo on the diagonal of L (used by the next step), stop test on tau.
    """
    prt = particles.prt
    mass = particles.mass
    x_ref = particles.x_ref
    net = particles.net
    slot_ptr = particles.slot_ptr
    pint = pairs.pint
    pflt = pairs.pflt
    spring = pairs.spring
    slots = pairs.slots
    h = cell.h
    flip = cell.flip
    h_ref_inv = cell.h_ref_inv
    grad = cell.grad
    par = control.par
    servo = control.servo
    stop = control.stop
    acc = control.acc
    pair_chunks = chunks.pair_chunks
    particle_chunks = chunks.particle_chunks
    pair_sums = chunks.pair_sums
    particle_sums = chunks.particle_sums
    dt = par[PAR_DT]
    alpha = par[PAR_LOCAL_DAMPING]
    skin = par[PAR_SKIN]
    max_diameter = par[PAR_MAX_DIAMETER]
    thick = par[PAR_THICKNESS]
    e_star = par[PAR_E_STAR]
    g_star = par[PAR_G_STAR]
    mu = par[PAR_FRICTION]
    beta = par[PAR_VISCOUS_DAMPING]
    n_pair_chunks = pair_chunks.shape[0] - 1
    n_particle_chunks = particle_chunks.shape[0] - 1
    gather = True  # the slots hold the forces; net holds zeros
    if phase == 1:
        net[:, :] = 0.0
    done = 0
    while done < nsteps:
        l00 = grad[0, 0]
        l01 = grad[0, 1]
        l10 = grad[1, 0]
        l11 = grad[1, 1]
        if phase == 0:
            # --- cell update first (particles need the new H only for the skin test)
            h00 = h[0, 0] + dt * (l00 * h[0, 0] + l01 * h[1, 0])
            h01 = h[0, 1] + dt * (l00 * h[0, 1] + l01 * h[1, 1])
            h10 = h[1, 0] + dt * (l10 * h[0, 0] + l11 * h[1, 0])
            h11 = h[1, 1] + dt * (l10 * h[0, 1] + l11 * h[1, 1])
            f00 = h00 * h_ref_inv[0, 0] + h01 * h_ref_inv[1, 0]
            f01 = h00 * h_ref_inv[0, 1] + h01 * h_ref_inv[1, 1]
            f10 = h10 * h_ref_inv[0, 0] + h11 * h_ref_inv[1, 0]
            f11 = h10 * h_ref_inv[0, 1] + h11 * h_ref_inv[1, 1]
            for c in prange(n_particle_chunks):
                _integrate_chunk(c, particle_chunks, particle_sums, prt, mass, x_ref, net,
                                 slot_ptr, slots, gather, dt, alpha,
                                 l00, l01, l10, l11, f00, f01, f10, f11)
            h[0, 0] = h00
            h[0, 1] = h01
            h[1, 0] = h10
            h[1, 1] = h11
            md2 = 0.0
            eloc = 0.0
            wkin = 0.0
            for c in range(n_particle_chunks):
                eloc += particle_sums[c, 0]
                wkin += particle_sums[c, 1]
                if particle_sums[c, 2] > md2:
                    md2 = particle_sums[c, 2]
            acc[ACC_LOCAL] += eloc
            acc[ACC_WORK] += wkin
            acc[ACC_LXX] = l00
            acc[ACC_LXY] = l01
            acc[ACC_LYX] = l10
            acc[ACC_LYY] = l11
            acc[ACC_DT_LAST] = dt  # the step's own dt, even if a rebuild changes par[PAR_DT]
            smin = sigma_min_2x2(f00, f01, f10, f11)
            if smin > 1.0:
                smin = 1.0
            if 2.0 * math.sqrt(md2) >= smin * skin - (1.0 - smin) * max_diameter:
                return done, NEED_REBUILD
        # --- forces at the new positions
        dts = acc[ACC_DT_LAST]
        hr00 = h[0, 0] * flip[0, 0] + h[0, 1] * flip[1, 0]
        hr01 = h[0, 0] * flip[0, 1] + h[0, 1] * flip[1, 1]
        hr10 = h[1, 0] * flip[0, 0] + h[1, 1] * flip[1, 0]
        hr11 = h[1, 0] * flip[0, 1] + h[1, 1] * flip[1, 1]
        # fused: the slots are written only where a caller may read them (the last step of
        # this call; every step when a stop test may end the call)
        write_slots = (not fused) or done + 1 == nsteps or stop[0] > 0.0
        for c in prange(n_pair_chunks):
            _pair_chunk(c, pair_chunks, pair_sums, prt, net, pint, pflt, spring, slots, fused,
                        write_slots, hr00, hr01, hr10, hr11, l00, l01, l10, l11, dts,
                        e_star, g_star, mu, beta)
        sxx = 0.0
        sxy = 0.0
        syx = 0.0
        syy = 0.0
        efr = 0.0
        evi = 0.0
        for c in range(n_pair_chunks):
            sxx += pair_sums[c, 0]
            sxy += pair_sums[c, 1]
            syx += pair_sums[c, 2]
            syy += pair_sums[c, 3]
            efr += pair_sums[c, 4]
            evi += pair_sums[c, 5]
        gather = not fused
        acc[ACC_FRICTION] += efr
        acc[ACC_VISCOUS] += evi
        # work on the cell by the contact stress, trapezoid over the step (L of the step)
        q00 = acc[ACC_LXX]
        q01 = acc[ACC_LXY]
        q10 = acc[ACC_LYX]
        q11 = acc[ACC_LYY]
        acc[ACC_WORK] -= 0.5 * dts * ((acc[ACC_SXX] + sxx) * q00 + (acc[ACC_SXY] + sxy) * q01
                                    + (acc[ACC_SYX] + syx) * q10 + (acc[ACC_SYY] + syy) * q11)
        acc[ACC_SXX] = sxx
        acc[ACC_SXY] = sxy
        acc[ACC_SYX] = syx
        acc[ACC_SYY] = syy
        acc[ACC_TIME] += dts
        acc[ACC_STEP] += 1.0
        done += 1
        phase = 0
        vol = abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]) * thick
        # --- stress servo (diagonal of L), soil sign: compression positive
        if servo[0] > 0.0:
            pt = 0.5 * (abs(servo[1]) + abs(servo[2]))
            gain = servo[3]
            rmax = servo[4]
            ex = gain * (sxx / vol - servo[1]) / pt
            ey = gain * (syy / vol - servo[2]) / pt
            if ex > rmax:
                ex = rmax
            elif ex < -rmax:
                ex = -rmax
            if ey > rmax:
                ey = rmax
            elif ey < -rmax:
                ey = -rmax
            grad[0, 0] = ex
            grad[1, 1] = ey
        # --- stop test on tau = sigma_xy (soil convention: tau = -S_xy / V)
        if stop[0] > 0.0:
            tau = -sxy / vol
            if stop[2] > 0.0:
                if tau >= stop[1]:
                    return done, STOPPED
            elif tau <= stop[1]:
                return done, STOPPED
    return done, DONE


# Each entry point exists twice, compiled from the same source: ``parallel=True`` (chunks in
# ``prange``) for several threads, and serial for one thread, which skips the threading
# layer altogether (its cost per parallel region differs between numba's layers) and runs
# fused (``run_steps_serial(..., fused=True, ...)``: net forces summed in the pair pass). Same
# chunks, same order of every sum: the same bits. The serial variants release the GIL, so two
# simulations can run at the same time in two Python threads (the e_max and e_min compactions).
compute_forces = njit(cache=True, parallel=True)(_compute_forces)
compute_forces_serial = njit(cache=True, nogil=True)(_copy_function(_compute_forces,
                                                                    "_compute_forces_serial"))
run_steps = njit(cache=True, parallel=True)(_run_steps)
run_steps_serial = njit(cache=True, nogil=True)(_copy_function(_run_steps,
                                                               "_run_steps_serial"))
