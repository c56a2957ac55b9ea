"""Contact model ``linear_elastic``: the paper's linear elastic model (Eq. 8-11).

Normal force ``F_n = k_n u_n`` (Eq. 8), tangential force from an incremental spring
``F_t = k_t u_t`` limited by Coulomb friction ``mu F_n`` (Eq. 9).  Stiffness from the
effective modulus and stiffness ratio (Eq. 10-11)::

    k_n = pi E min(r, r')^2 / (r + r')    particle-particle
    k_n = pi E r                           particle-wall (the wall is rigid)
    k_t = k_n / kr

or given directly (``normal_stiffness``, ``shear_stiffness``).  An optional normal viscous
dashpot ``c_n = 2 zeta sqrt(k_n m_eff)`` is set by a coefficient of restitution ``e``.
``dashpot`` says how the normal force ends an impact:

* ``no_tension`` (default, PFC's default mode): ``F_n = max(k_n u_n + c_n du_n/dt, 0)``, the
  contact never pulls; the bodies part when the force reaches zero, before the overlap
  does, at ``omega_d t* = atan2(2 zeta s, 2 zeta^2 - 1)`` (``s = sqrt(1 - zeta^2)``), so
  ``e = exp(-zeta omega_d t* / s)`` for zeta < 1 (e = exp(-2) at critical damping) and
  the overdamped roots' counterpart above it (:mod:`dem_core.dashpot`); zeta is
  that relation inverted (e = 0.3: zeta = 0.497).  The friction limit ``mu F_n`` then
  sees the whole normal impulse, so a sliding oblique impact's tangential impulse is
  mu m (1 + e) v_n, as the impulse relations say.
* ``full`` (LAMMPS/LIGGGHTS ``hooke``): the dashpot may pull while the overlap closes,
  ``zeta = -ln e / sqrt(pi^2 + ln^2 e)`` (e = 0.3: zeta = 0.358).  The friction limit
  ``mu max(F_n, 0)`` sees only the push, larger than the net normal impulse: the sliding
  impact's tangential impulse is 3 % above the relation at e = 0.5.

Either gives the requested e as dt -> 0.  At a finite step the error is of first order
in omega dt (``omega = sqrt(k_n / m_eff)``): the dashpot force jumps to c v at the first
touch, which falls between two steps.  Measured on a sphere-wall impact
(``benchmarks/restitution_dt.py``), relative error of e in per cent, the mean over eight
start phases (their standard deviation), dt a fraction f of 2/omega (the default
``safety_factor`` 0.25 of a scene's critical step is f <= 0.25)::

    no_tension  f = 0.005        0.02         0.05         0.1          0.2
    e = 0.1        -1.0 (0.7)   -3.2 (2.9)   -7.7 (7.4)  -14.9 (15.8) -15 (45)
    e = 0.3        -0.3 (0.3)   -0.8 (1.2)   -1.8 (3.0)   -3.3 (6.3)   -5.5 (14)
    e = 0.5        -0.1 (0.2)   -0.2 (0.6)   -0.5 (1.5)   -0.8 (3.2)   -1.0 (7.3)
    e = 0.8        -0.0 (0.0)   -0.0 (0.2)   +0.0 (0.4)   +0.1 (0.8)   +0.3 (2.7)
    full
    e = 0.1        -1.1 (0.0)   -3.8 (2.0)  -10.3 (5.4)  -21.0 (7.9)  -41 (0.5)
    e = 0.3        -0.3 (0.0)   -0.7 (1.4)   -1.7 (0.0)   -3.0 (4.7)   -4.2 (16)
    e = 0.5        -0.1 (0.2)   -0.2 (0.0)   -0.4 (1.9)   -0.6 (4.4)   +0.1 (9.6)

Every impact within 1 % (mean plus one deviation) needs f <= 0.005 at e = 0.1 to 0.3
(about 300 steps per contact), f <= 0.02 at 0.5 and f <= 0.1 at 0.8; a packing's mean
restitution is the phase average (the mean).  ``restitution_tolerance: tol`` asks for it:
an automatic time step then stays at or below ``f = tol e / (1.5 (1 - e))`` of 2/omega of
the stiffest contact of the group pair, a bound above every cell of the table in both
modes (mean plus deviation <= 1.5 f (1 - e) / e), conservative by 1.3x at e = 0.95 to 5x
at e = 0.05 (e = 0.3, tol = 0.01: f = 0.0029, about 600 steps per contact).
History per contact (6 values): the tangential spring vector, then ``k_n``, ``k_t`` and
the dashpot coefficient ``c_n`` [N s/m], computed once when the contact is born, and with
the energy account open a seventh, the normal dashpot force of the last step [N] (YADE's
split: contact parameters are set at creation; the radii and masses of a contact do not
change while it lasts).  ``k_n = 0`` marks a pair that is not in contact.  The friction
coefficient is read from the table every step, so changing it between stages acts at once
on existing contacts; a new modulus applies to contacts formed after the change.
"""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.config import jit, pjit
from dem_core.dashpot import linear_damping_ratio
from dem_core.kernels.pairs import (
    N_CONTACT_STATS,
    NO_ENERGY,
    NO_STATS,
    add_energy,
    add_pair_force,
    add_stats,
    add_wall_force,
    add_wall_stiffness,
    clear_history,
    coulomb_spring,
    count_contact,
    count_energy,
    relative_velocity,
    slip_work,
    sphere_pair,
    tangential_spring,
    wall_relative_velocity,
)
from dem_core.kernels.walls import wall_gap

MODE_MODULUS = 0.0
MODE_STIFFNESS = 1.0
# coefficient row layout
C_MODE, C_A, C_B, C_MU, C_TWO_ZETA, C_NO_TENSION, C_DT_FRACTION = range(7)
#: the time-step rule of ``restitution_tolerance``: dt <= tol e / (RULE (1 - e)) x 2/omega
RESTITUTION_RULE = 1.5
# history layout
H_KN, H_KS, H_CN, H_FD = 3, 4, 5, 6


class Params(BaseModel):
    """Parameters of one group pair."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    effective_modulus: float | None = Field(
        None, gt=0, description="effective modulus E [Pa] (Eq. 10); or give normal_stiffness")
    stiffness_ratio: float | None = Field(
        None, gt=0, description="kr = k_n / k_t [-] (Eq. 11); with effective_modulus")
    normal_stiffness: float | None = Field(None, gt=0, description="k_n [N/m], instead of E")
    shear_stiffness: float | None = Field(None, ge=0, description="k_t [N/m], with normal_stiffness")
    friction_coefficient: float = Field(..., ge=0, description="Coulomb friction mu [-]")
    restitution_coefficient: float = Field(
        1.0, gt=0, le=1, description="normal coefficient of restitution e [-] (1: no dashpot)")
    dashpot: Literal["no_tension", "full"] = Field(
        "no_tension", description="no_tension: the normal force never pulls (PFC's default); "
        "full: the dashpot may pull as an impact ends (LAMMPS/LIGGGHTS hooke)")
    restitution_tolerance: float | None = Field(
        None, gt=0, le=0.5, description="relative error of e [-] each impact may have: an "
        "automatic time step stays at or below tol e / (1.5 (1 - e)) x 2/omega (None: no limit)")

    @model_validator(mode="after")
    def _one_stiffness_form(self):
        by_mod = self.effective_modulus is not None
        by_k = self.normal_stiffness is not None
        if by_mod == by_k:
            raise ValueError(
                "give either effective_modulus [Pa] (+ stiffness_ratio) or normal_stiffness "
                "[N/m] (+ shear_stiffness), not both and not neither")
        if by_mod and self.stiffness_ratio is None:
            raise ValueError("effective_modulus needs stiffness_ratio (kr = k_n/k_t, e.g. 1.167)")
        if by_mod and self.shear_stiffness is not None:
            raise ValueError("shear_stiffness goes with normal_stiffness; with "
                             "effective_modulus give stiffness_ratio")
        if by_k and self.stiffness_ratio is not None:
            raise ValueError("stiffness_ratio goes with effective_modulus; with "
                             "normal_stiffness give shear_stiffness")
        if by_k and self.shear_stiffness is None:
            raise ValueError("normal_stiffness needs shear_stiffness [N/m]")
        return self


def pack(p: Params) -> np.ndarray:
    """Coefficient row of a group pair (done once at set-up)."""
    row = np.zeros(7)
    if p.effective_modulus is not None:
        row[C_MODE], row[C_A], row[C_B] = MODE_MODULUS, p.effective_modulus, p.stiffness_ratio
    else:
        row[C_MODE], row[C_A], row[C_B] = MODE_STIFFNESS, p.normal_stiffness, p.shear_stiffness
    row[C_MU] = p.friction_coefficient
    row[C_TWO_ZETA] = 2.0 * linear_damping_ratio(p.restitution_coefficient, p.dashpot)
    row[C_NO_TENSION] = 1.0 if p.dashpot == "no_tension" else 0.0
    e = p.restitution_coefficient
    if p.restitution_tolerance is not None and e < 1.0:
        row[C_DT_FRACTION] = p.restitution_tolerance * e / (RESTITUTION_RULE * (1.0 - e))
    return row


def stiffness(row: np.ndarray, r_i: float, r_j: float | None) -> tuple[float, float, float, float]:
    """(k_n, k_t, k_bend, k_twist) of a contact; ``r_j=None`` for a wall."""
    kn, ks = _stiffness(row[C_MODE], row[C_A], row[C_B], r_i, -1.0 if r_j is None else r_j)
    return kn, ks, 0.0, 0.0


@jit(inline="always")
def _stiffness(mode, a, b, ri, rj):
    if mode == MODE_STIFFNESS:
        return a, b
    if rj < 0.0:  # wall (Eq. 10, second line)
        kn = math.pi * a * ri
    else:
        rmin = min(ri, rj)
        kn = math.pi * a * rmin * rmin / (ri + rj)
    return kn, kn / b


@jit(inline="always")
def _law(mu, kn, ks, cn, clip, overlap, vx, vy, vz, nx, ny, nz, h0, h1, h2, dt, energy):
    """Force on particle i (j pushes i along -n) and the new spring (h0, h1, h2);
    ``clip`` != 0: the normal force never pulls; with ``energy`` also the slip's work."""
    vn = vx * nx + vy * ny + vz * nz  # < 0: approaching
    fn = kn * overlap - cn * vn
    if clip != 0.0 and fn < 0.0:
        fn = 0.0
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    if mu == 0.0:  # frictionless: no tangential spring to carry (the Coulomb cap of 0
        # would cut any to 0, and slides whenever the surfaces move apart tangentially)
        sliding = vtx != 0.0 or vty != 0.0 or vtz != 0.0
        return (-fn * nx, -fn * ny, -fn * nz, 0.0, 0.0, 0.0, sliding, fn, vn, 0.0)
    t0, t1, t2 = tangential_spring(h0, h1, h2, nx, ny, nz, vtx, vty, vtz, dt)
    ftx, fty, ftz, h0, h1, h2, sliding = coulomb_spring(t0, t1, t2, ks, mu * max(fn, 0.0))
    slip = slip_work(t0, t1, t2, h0, h1, h2, vtx, vty, vtz, ks, dt) if energy and sliding else 0.0
    return (-fn * nx + ftx, -fn * ny + fty, -fn * nz + ftz, h0, h1, h2, sliding, fn, vn, slip)


@jit(inline="always")
def _energy(eacc, kn, ks, ov, fn, fd_before, vn, h0, h1, h2, slip, dt):
    """One contact's dissipation and strain energy into ``eacc`` (dem_core.kernels.pairs)."""
    return count_energy(eacc, fn, kn * ov, fd_before, vn, 0.5 * kn * ov * ov,
                        ks * ks * (h0 * h0 + h1 * h1 + h2 * h2), ks, slip, 0.0, dt)


@pjit
def pair_kernel(contacts, particles, table, model_of, model_id, dt, out):
    """Particle-particle contacts (see :mod:`dem_core.kernels.pairs` for the contract)."""
    pi_ = contacts.pair_i
    pj_ = contacts.pair_j
    hist = contacts.hist
    chunks = contacts.chunks
    pos = particles.position
    vel = particles.velocity
    omg = particles.angular_velocity
    rad = particles.radius
    grp = particles.group
    invm = particles.inv_mass
    force = out.force
    torque = out.torque
    stats = out.stats
    energy = stats.shape[1] > N_CONTACT_STATS  # the simulation accounts energy
    # (fields unpacked before prange: see dem_core.kernels.pairs)
    for t in numba.prange(chunks.shape[0] - 1):
        acc = NO_STATS
        eacc = NO_ENERGY
        for k in range(chunks[t], chunks[t + 1]):
            i = pi_[k]
            j = pj_[k]
            gi = grp[i]
            gj = grp[j]
            if model_of[gi, gj] != model_id:
                continue
            ov, nx, ny, nz = sphere_pair(pos, rad, i, j)
            if ov <= 0.0:
                if hist[k, H_KN] != 0.0:  # the contact ends: forget it
                    clear_history(hist, k, hist.shape[1])
                continue
            ri = rad[i]
            rj = rad[j]
            kn = hist[k, H_KN]
            if kn == 0.0:  # born this step
                row = table[gi, gj]
                kn, ks = _stiffness(row[C_MODE], row[C_A], row[C_B], ri, rj)
                isum = invm[i] + invm[j]
                meff = 1.0 / isum if isum > 0.0 else 0.0
                hist[k, H_KN] = kn
                hist[k, H_KS] = ks
                hist[k, H_CN] = row[C_TWO_ZETA] * math.sqrt(kn * meff)
            ks = hist[k, H_KS]
            cn = hist[k, H_CN]
            li = ri - 0.5 * ov
            lj = rj - 0.5 * ov
            vx, vy, vz = relative_velocity(vel, omg, i, j, li, lj, nx, ny, nz)
            fx, fy, fz, h0, h1, h2, sl, fn, vn, slip = _law(
                table[gi, gj, C_MU], kn, ks, cn, table[gi, gj, C_NO_TENSION], ov, vx, vy, vz,
                nx, ny, nz, hist[k, 0], hist[k, 1], hist[k, 2], dt, energy)
            hist[k, 0] = h0
            hist[k, 1] = h1
            hist[k, 2] = h2
            add_pair_force(force, torque, t, i, j, fx, fy, fz, li, lj, nx, ny, nz)
            acc = count_contact(acc, fx, fy, fz, ov / min(ri, rj), sl)
            if energy:
                eacc = _energy(eacc, kn, ks, ov, fn, hist[k, H_FD], vn, h0, h1, h2, slip, dt)
                hist[k, H_FD] = fn - kn * ov
        add_stats(stats, t, acc)
        if energy:
            add_energy(stats, t, eacc)


@pjit
def wall_kernel(contacts, particles, walls, table, model_of, model_id, dt, out):
    """Particle-wall contacts; the wall's resultant and contact stiffness are summed."""
    wl = contacts.wall
    pl = contacts.particle
    hist = contacts.hist
    chunks = contacts.chunks
    pos = particles.position
    vel = particles.velocity
    wv = particles.angular_velocity
    rad = particles.radius
    grp = particles.group
    invm = particles.inv_mass
    wkind = walls.kind
    wpoint = walls.point
    waxis = walls.axis
    wrad = walls.radius
    wext = walls.extent
    wvel = walls.velocity
    wrate = walls.radius_rate
    wgrp = walls.group
    force = out.force
    torque = out.torque
    wforce = out.wall_force
    wstiff = out.wall_stiffness
    stats = out.stats
    energy = stats.shape[1] > N_CONTACT_STATS
    for t in numba.prange(chunks.shape[0] - 1):
        acc = NO_STATS
        eacc = NO_ENERGY
        for k in range(chunks[t], chunks[t + 1]):
            w = wl[k]
            i = pl[k]
            gi = grp[i]
            gw = wgrp[w]
            if model_of[gi, gw] != model_id:
                continue
            ri = rad[i]
            gap, nx, ny, nz = wall_gap(wkind[w], wpoint[w], waxis[w], wrad[w], wext[w],
                                       pos[i, 0], pos[i, 1], pos[i, 2], ri)
            if gap >= 0.0:
                if hist[k, H_KN] != 0.0:
                    clear_history(hist, k, hist.shape[1])
                continue
            ov = -gap
            kn = hist[k, H_KN]
            if kn == 0.0:
                row = table[gi, gw]
                kn, ks = _stiffness(row[C_MODE], row[C_A], row[C_B], ri, -1.0)
                im = invm[i]
                meff = 1.0 / im if im > 0.0 else 0.0
                hist[k, H_KN] = kn
                hist[k, H_KS] = ks
                hist[k, H_CN] = row[C_TWO_ZETA] * math.sqrt(kn * meff)
            ks = hist[k, H_KS]
            cn = hist[k, H_CN]
            li = ri - 0.5 * ov
            vx, vy, vz = wall_relative_velocity(vel, wv, i, li, wvel, wrate, w, nx, ny, nz)
            fx, fy, fz, h0, h1, h2, sl, fn, vn, slip = _law(
                table[gi, gw, C_MU], kn, ks, cn, table[gi, gw, C_NO_TENSION], ov, vx, vy, vz,
                nx, ny, nz, hist[k, 0], hist[k, 1], hist[k, 2], dt, energy)
            hist[k, 0] = h0
            hist[k, 1] = h1
            hist[k, 2] = h2
            add_wall_force(force, torque, wforce, t, i, w, fx, fy, fz, li, nx, ny, nz)
            add_wall_stiffness(wstiff, t, w, kn, fx, fy, fz, nx, ny, nz)
            acc = count_contact(acc, fx, fy, fz, ov / ri, sl)
            if energy:
                eacc = _energy(eacc, kn, ks, ov, fn, hist[k, H_FD], vn, h0, h1, h2, slip, dt)
                hist[k, H_FD] = fn - kn * ov
        add_stats(stats, t, acc)
        if energy:
            add_energy(stats, t, eacc)


@jit
def pair_forces(contacts, particles, table, model_of, model_id, out):
    """Current force on i of each of this model's touching pairs into ``out[k]`` [N]
    (spring ``k_n u_n`` plus dashpot, and the capped tangential spring); history is not
    changed.  Used for snapshots and micro analysis, not in the stepping loop."""
    pi_ = contacts.pair_i
    pj_ = contacts.pair_j
    hist = contacts.hist
    pos = particles.position
    vel = particles.velocity
    omg = particles.angular_velocity
    rad = particles.radius
    grp = particles.group
    for k in range(out.shape[0]):
        i = pi_[k]
        j = pj_[k]
        if model_of[grp[i], grp[j]] != model_id or hist[k, H_KN] == 0.0:
            continue
        ov, nx, ny, nz = sphere_pair(pos, rad, i, j)
        if ov <= 0.0:
            continue
        li = rad[i] - 0.5 * ov
        lj = rad[j] - 0.5 * ov
        vx, vy, vz = relative_velocity(vel, omg, i, j, li, lj, nx, ny, nz)
        fn = hist[k, H_KN] * ov - hist[k, H_CN] * (vx * nx + vy * ny + vz * nz)
        if table[grp[i], grp[j], C_NO_TENSION] != 0.0 and fn < 0.0:
            fn = 0.0
        ks = hist[k, H_KS]
        out[k, 0] = -fn * nx + ks * hist[k, 0]
        out[k, 1] = -fn * ny + ks * hist[k, 1]
        out[k, 2] = -fn * nz + ks * hist[k, 2]


@jit
def wall_forces(contacts, particles, walls, table, model_of, model_id, out):
    """As :func:`pair_forces` for particle-wall pairs (force on the particle)."""
    wl = contacts.wall
    pl = contacts.particle
    hist = contacts.hist
    pos = particles.position
    vel = particles.velocity
    wv = particles.angular_velocity
    rad = particles.radius
    grp = particles.group
    wgrp = walls.group
    for k in range(out.shape[0]):
        w = wl[k]
        i = pl[k]
        if model_of[grp[i], wgrp[w]] != model_id or hist[k, H_KN] == 0.0:
            continue
        ri = rad[i]
        gap, nx, ny, nz = wall_gap(walls.kind[w], walls.point[w], walls.axis[w], walls.radius[w],
                                   walls.extent[w], pos[i, 0], pos[i, 1], pos[i, 2], ri)
        if gap >= 0.0:
            continue
        ov = -gap
        li = ri - 0.5 * ov
        vx, vy, vz = wall_relative_velocity(vel, wv, i, li, walls.velocity, walls.radius_rate, w,
                                            nx, ny, nz)
        fn = hist[k, H_KN] * ov - hist[k, H_CN] * (vx * nx + vy * ny + vz * nz)
        if table[grp[i], wgrp[w], C_NO_TENSION] != 0.0 and fn < 0.0:
            fn = 0.0
        ks = hist[k, H_KS]
        out[k, 0] = -fn * nx + ks * hist[k, 0]
        out[k, 1] = -fn * ny + ks * hist[k, 1]
        out[k, 2] = -fn * nz + ks * hist[k, 2]


def row_damping_ratio(row: np.ndarray) -> float:
    """zeta of the normal dashpot of a packed row (for the core's critical time step)."""
    return 0.5 * float(row[C_TWO_ZETA])


def row_accuracy_fraction(row: np.ndarray) -> float:
    """The largest dt / (2/omega_n) that ``restitution_tolerance`` allows (inf: none)."""
    f = float(row[C_DT_FRACTION])
    return f if f > 0.0 else math.inf


class LinearElastic:
    """Plugin object registered under ``linear_elastic`` (entry point group
    ``dem_core.contact_models``)."""

    name = "linear_elastic"
    Params = Params
    history_width = 6
    energy_history = 1  # the last step's normal dashpot force, kept while the account is open
    n_coefficients = 7
    pack = staticmethod(pack)
    stiffness = staticmethod(stiffness)
    damping_ratio = staticmethod(row_damping_ratio)
    accuracy_fraction = staticmethod(row_accuracy_fraction)
    example = {"normal_stiffness": 1.0e5, "shear_stiffness": 8.0e4, "friction_coefficient": 0.5}
    provides_wall_stiffness = True  # the wall kernel adds k_n and the pressing force
    accounts_energy = True  # its kernels add friction, dashpot and strain energy
    pair_kernel = pair_kernel
    wall_kernel = wall_kernel
    pair_forces = pair_forces
    wall_forces = wall_forces
