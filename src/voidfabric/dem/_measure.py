"""Compiled measurement kernels (serial, fixed order: deterministic)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def pair_branch(x, hr, psh, k, i, j):
    """Branch vector (m) of pair k from particle i to the image x_j + H n_k of particle j
    (``hr`` the engine's cell, ``psh`` the pairs' image shifts n)."""
    lx = x[j, 0] + hr[0, 0] * psh[k, 0] + hr[0, 1] * psh[k, 1] - x[i, 0]
    ly = x[j, 1] + hr[1, 0] * psh[k, 0] + hr[1, 1] * psh[k, 1] - x[i, 1]
    return lx, ly


@njit(cache=True, nogil=True)
def contact_measures(x, rad, pairs, slot, spring, slots, hr, estar, gstar, slot_ptr):
    """Per-contact and per-particle quantities at the current state.

    Returns ``(ncont, count, e_normal, e_tangential, mean_contact_force, mean_net_force,
    max_rel_overlap)`` where ``count`` is the number of contacts of each particle
    and the energies are the Hertz normal energy ``8/15 E* sqrt(R*) delta^(5/2)`` and the
    tangential spring energy ``spring^2 / (2 k_t)`` (J).
    """
    n = x.shape[0]
    npair = pairs.shape[0]
    pi = pairs[:, 0]
    pj = pairs[:, 1]
    psh = pairs[:, 2:]
    count = np.zeros(n, dtype=np.int64)
    ncont = 0
    en = 0.0
    et = 0.0
    fsum = 0.0
    maxrel = 0.0
    for k in range(npair):
        i = pi[k]
        j = pj[k]
        lx, ly = pair_branch(x, hr, psh, k, i, j)
        rs = rad[i] + rad[j]
        d2 = lx * lx + ly * ly
        if d2 >= rs * rs:
            continue
        delta = rs - math.sqrt(d2)
        rstar = rad[i] * rad[j] / rs
        s = math.sqrt(rstar * delta)
        en += (8.0 / 15.0) * estar * math.sqrt(rstar) * delta * delta * math.sqrt(delta)
        kt = 8.0 * gstar * s
        if kt > 0.0:
            et += 0.5 * spring[k] * spring[k] / kt
        ncont += 1
        count[i] += 1
        count[j] += 1
        sj = slot[k, 1]
        fsum += math.sqrt(slots[sj, 0] * slots[sj, 0] + slots[sj, 1] * slots[sj, 1])
        rel = delta / min(rad[i], rad[j])
        if rel > maxrel:
            maxrel = rel
    netsum = 0.0
    for i in range(n):
        fx = 0.0
        fy = 0.0
        for q in range(slot_ptr[i], slot_ptr[i + 1]):
            fx += slots[q, 0]
            fy += slots[q, 1]
        netsum += math.sqrt(fx * fx + fy * fy)
    mean_cf = fsum / ncont if ncont > 0 else 0.0
    mean_net = netsum / n
    return ncont, count, en, et, mean_cf, mean_net, maxrel


@njit(cache=True, nogil=True)
def rattler_free(x, rad, pi, pj, psh, hr, count_in, min_contacts):
    """Iteratively remove particles with fewer than ``min_contacts`` contacts.

    Returns ``(n_kept, contacts_kept)``.
    """
    n = x.shape[0]
    count = count_in.copy()
    alive = np.ones(n, dtype=np.bool_)
    npair = pi.shape[0]
    incont = np.zeros(npair, dtype=np.bool_)
    for k in range(npair):
        i = pi[k]
        j = pj[k]
        lx, ly = pair_branch(x, hr, psh, k, i, j)
        rs = rad[i] + rad[j]
        incont[k] = lx * lx + ly * ly < rs * rs
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if alive[i] and count[i] < min_contacts:
                alive[i] = False
                changed = True
        if changed:
            for k in range(npair):
                if incont[k] and not (alive[pi[k]] and alive[pj[k]]):
                    incont[k] = False
                    count[pi[k]] -= 1
                    count[pj[k]] -= 1
    nk = 0
    for i in range(n):
        if alive[i]:
            nk += 1
    ck = 0
    for k in range(npair):
        if incont[k]:
            ck += 1
    return nk, ck


@njit(cache=True, nogil=True)
def stiffness_rates(x, rad, mass, inertia, pi, pj, psh, hr, estar, gstar):
    """Largest Gershgorin bound of omega^2 (1/s^2) over particles from current contacts.

    Per contact the normal tangent stiffness ``k_n = 2 E* sqrt(R* delta)`` couples the
    translations (``1/m_i + 1/m_j``) and the tangential ``k_t = 8 G* sqrt(R* delta)`` also the
    rotations (``+ a_i^2/I_i + a_j^2/I_j``); each particle sums its contacts. Returns 0 when
    there is no contact.
    """
    n = x.shape[0]
    lam = np.zeros(n)
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        lx, ly = pair_branch(x, hr, psh, k, i, j)
        rs = rad[i] + rad[j]
        d2 = lx * lx + ly * ly
        if d2 >= rs * rs:
            continue
        delta = rs - math.sqrt(d2)
        s = math.sqrt(rad[i] * rad[j] / rs * delta)
        kn = 2.0 * estar * s
        kt = 8.0 * gstar * s
        ai = rad[i] - 0.5 * delta
        aj = rad[j] - 0.5 * delta
        inv = 1.0 / mass[i] + 1.0 / mass[j]
        rot = ai * ai / inertia[i] + aj * aj / inertia[j]
        q = kn * inv + kt * (inv + rot)
        lam[i] += q
        lam[j] += q
    return lam.max() if n > 0 else 0.0
