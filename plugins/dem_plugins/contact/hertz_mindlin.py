"""Contact model ``hertz_mindlin``: Hertz normal force, no-slip Mindlin tangential spring.

``F_n = 4/3 E* sqrt(R*) d^(3/2)`` (overlap d [m]); tangential ``F_t = k_t u_t`` from an incremental
spring, ``k_t = 8 G* sqrt(R* d)``, capped by Coulomb friction ``mu F_n``.  ``1/E* = (1 - nu1^2)/E1 +
(1 - nu2^2)/E2``, ``1/G* = (2 - nu1)/G1 + (2 - nu2)/G2`` (``G = E/(2 (1 + nu))``), ``R* = r1 r2/(r1 + r2)``.
A wall is flat at the contact (R* = r) and rigid (its terms 0) unless given ``wall_youngs_modulus``
and ``wall_poissons_ratio``: LIGGGHTS and YADE mix a wall's own material in like a particle's, so
give the walls' values to rerun their scenes.  A coefficient of restitution e sets dashpots
``c sqrt(S m*)`` [N s/m] with ``S = 2 E* sqrt(R* d)`` (normal) or ``k_t`` (tangential, while the
contact sticks), e exact whatever the speed: ``dashpot: no_tension`` (default) holds F_n >= 0
and takes c from the impact integrated once (:func:`dem_core.dashpot.hertz_damping`); ``full``
lets the dashpot pull as an impact ends, with LIGGGHTS's ``hertz`` constant ``c = -2 sqrt(5/6)
beta``, ``beta = ln e / sqrt(ln^2 e + pi^2)``.
History (6): the spring [m], ``2 E* sqrt(R*)``, ``8 G* sqrt(R*)`` [N/m^1.5], ``c sqrt(m*)``
[kg^0.5], set when the contact is born (0: none); with the energy account open the last
step's normal dashpot force [N].  The critical time step takes the
stiffness at the overlap ``max_relative_overlap`` x the smaller radius, an upper bound while the
overlaps stay below it (the run's max overlap statistic tells).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.config import jit
from dem_core.dashpot import hertz_damping
from dem_core.kernels import pairs as kp
from dem_core.kernels.law_kernels import build

C_E, C_G, C_EW, C_GW, C_MU, C_DAMP, C_OVERLAP, C_NO_TENSION = range(8)  # E*, G* [Pa], mu, c, ...
H_A, H_B, H_C, H_FD = 3, 4, 5, 6  # history: 2 E* sqrt(R*), 8 G* sqrt(R*), c sqrt(m*), F_d


class Params(BaseModel):
    """Parameters of one group pair: the particles' material, the other group's if it differs
    (a contact entry between two groups), the walls' if they are not rigid.  Particle-wall
    contacts take the first material for the particle."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    youngs_modulus: float = Field(..., gt=0, description="E of the particles [Pa]")
    poissons_ratio: float = Field(..., gt=-1, le=0.5, description="nu of the particles [-]")
    partner_youngs_modulus: float | None = Field(None, gt=0, description="E of the other group [Pa]")
    partner_poissons_ratio: float | None = Field(None, gt=-1, le=0.5, description="its nu [-]")
    wall_youngs_modulus: float | None = Field(None, gt=0, description="E of walls [Pa] (none: rigid)")
    wall_poissons_ratio: float | None = Field(None, gt=-1, le=0.5, description="nu of walls [-]")
    friction_coefficient: float = Field(..., ge=0, description="Coulomb friction mu [-]")
    restitution_coefficient: float = Field(1.0, gt=0, le=1, description="e [-] (1: no dashpots)")
    dashpot: Literal["no_tension", "full"] = Field(
        "no_tension", description="no_tension: F_n never pulls (PFC's default); full: it may "
        "as an impact ends (LIGGGHTS hertz)")
    max_relative_overlap: float = Field(0.05, gt=0, le=0.5, description="largest d / r [-] (time step)")

    @model_validator(mode="after")
    def _in_pairs(self):
        for w in ("partner", "wall"):
            given = getattr(self, f"{w}_youngs_modulus"), getattr(self, f"{w}_poissons_ratio")
            if (given[0] is None) != (given[1] is None):
                raise ValueError(f"give {w}_youngs_modulus [Pa] and {w}_poissons_ratio [-] together")
        return self


def _compliance(e, nu) -> tuple[float, float]:
    """((1 - nu^2)/E, (2 - nu)/G) [1/Pa] of one body; (0, 0) for a rigid one (E None)."""
    return (0.0, 0.0) if e is None else ((1 - nu * nu) / e, 2 * (2 - nu) * (1 + nu) / e)


def pack(p: Params) -> np.ndarray:
    """Coefficient row of a group pair (done once at set-up)."""
    e1, g1 = _compliance(p.youngs_modulus, p.poissons_ratio)
    e2, g2 = (e1, g1) if p.partner_youngs_modulus is None else _compliance(
        p.partner_youngs_modulus, p.partner_poissons_ratio)
    ew, gw = _compliance(p.wall_youngs_modulus, p.wall_poissons_ratio)
    return np.array([1 / (e1 + e2), 1 / (g1 + g2), 1 / (e1 + ew), 1 / (g1 + gw), p.friction_coefficient,
                     hertz_damping(p.restitution_coefficient, p.dashpot), p.max_relative_overlap,
                     1.0 if p.dashpot == "no_tension" else 0.0])


def stiffness(row: np.ndarray, r_i: float, r_j: float | None) -> tuple[float, float, float, float]:
    """(k_n, k_t, 0, 0) [N/m]: ``dF_n/dd = 2 E* sqrt(R* d)`` and ``8 G* sqrt(R* d)`` at the
    overlap d = ``max_relative_overlap`` x the smaller radius; ``r_j=None`` for a wall."""
    wall = r_j is None
    rs = r_i if wall else r_i * r_j / (r_i + r_j)
    s = math.sqrt(rs * row[C_OVERLAP] * (r_i if wall else min(r_i, r_j)))
    return 2.0 * row[C_EW if wall else C_E] * s, 8.0 * row[C_GW if wall else C_G] * s, 0.0, 0.0


@jit(inline="always")
def begin(hist, k, d, row, wall, rs, inv_mass_sum, dt):
    """Whether contact k (overlap d [m]) touches; a new one gets its constants (R* [m], 1/m*
    [1/kg]), an ended one is forgotten; dt = 0 writes nothing (see law_kernels)."""
    if dt == 0.0 or d <= 0.0:
        if dt > 0.0 and hist[k, H_A] != 0.0:
            kp.clear_history(hist, k, hist.shape[1])
        return d > 0.0 and hist[k, H_A] != 0.0
    if hist[k, H_A] == 0.0:
        e_star, g_star = (row[C_EW], row[C_GW]) if wall else (row[C_E], row[C_G])
        hist[k, H_A], hist[k, H_B] = 2.0 * e_star * math.sqrt(rs), 8.0 * g_star * math.sqrt(rs)
        hist[k, H_C] = row[C_DAMP] / math.sqrt(inv_mass_sum) if inv_mass_sum > 0.0 else 0.0
    return True


@jit(inline="always")
def force(row, hist, k, d, vx, vy, vz, nx, ny, nz, dt, energy):
    """Force [N] on particle i, whether it slides, S_n [N/m] and, with ``energy``, this
    step's friction and dashpot work and the strain energy now [J] (else zeros); the new
    spring into ``hist[k, :3]`` unless dt = 0."""
    sq, c, mu = math.sqrt(d), hist[k, H_C], row[C_MU]
    sn, kt = hist[k, H_A] * sq, hist[k, H_B] * sq  # S_n = 2 E* sqrt(R* d), k_t [N/m]
    vn = vx * nx + vy * ny + vz * nz  # < 0: approaching
    fe = sn * d * (2.0 / 3.0)
    fn = fe - c * math.sqrt(sn) * vn
    if row[C_NO_TENSION] != 0.0 and fn < 0.0:
        fn = 0.0
    vtx, vty, vtz = vx - vn * nx, vy - vn * ny, vz - vn * nz
    h0, h1, h2 = kp.tangential_spring(hist[k, 0], hist[k, 1], hist[k, 2], nx, ny, nz, vtx, vty, vtz, dt)
    fmax = mu * max(fn, 0.0)
    t0, t1, t2 = h0, h1, h2  # the trial spring (energy)
    ftx, fty, ftz, h0, h1, h2, sliding = kp.coulomb_spring(h0, h1, h2, kt, fmax)
    tdash = 0.0
    if not sliding:  # spring and dashpot together within mu F_n, or the contact slides
        ct = c * math.sqrt(kt)
        ftx, fty, ftz = ftx + ct * vtx, fty + ct * vty, ftz + ct * vtz
        f2 = ftx * ftx + fty * fty + ftz * ftz
        tdash = ct * (vtx * vtx + vty * vty + vtz * vtz) * dt
        if f2 > fmax * fmax:
            s = fmax / math.sqrt(f2)
            ftx, fty, ftz, sliding, tdash = ftx * s, fty * s, ftz * s, True, 0.0
            if kt > 0.0:
                h0, h1, h2 = ftx / kt, fty / kt, ftz / kt
    fr, dp, se = kp.NO_ENERGY
    if energy:  # (the account's column H_FD exists)
        slip = kp.slip_work(t0, t1, t2, h0, h1, h2, vtx, vty, vtz, kt, dt) if sliding else 0.0
        fr, dp, se = kp.count_energy(kp.NO_ENERGY, fn, fe, hist[k, H_FD], vn, 0.4 * fe * d,
                                     kt * kt * (h0 * h0 + h1 * h1 + h2 * h2), kt, slip, tdash, dt)
        if dt > 0.0:
            hist[k, H_FD] = fn - fe
    if dt > 0.0:
        hist[k, 0], hist[k, 1], hist[k, 2] = h0, h1, h2
    return -fn * nx + ftx, -fn * ny + fty, -fn * nz + ftz, sliding, sn, fr, dp, se


pair_kernel, wall_kernel, pair_forces, wall_forces = build(__name__)


class HertzMindlin:
    """Plugin object registered under ``hertz_mindlin`` (``dem_core.contact_models``)."""

    name = "hertz_mindlin"
    Params = Params
    history_width = 6
    energy_history = 1  # the last step's normal dashpot force, kept while the account is open
    n_coefficients = 8
    pack = staticmethod(pack)
    stiffness = staticmethod(stiffness)
    damping_ratio = staticmethod(lambda row: 0.5 * float(row[C_DAMP]))  # zeta = c / 2
    example = {"youngs_modulus": 1.0e7, "poissons_ratio": 0.25, "friction_coefficient": 0.5}
    provides_wall_stiffness = True  # law_kernels' wall kernel adds S_n and the pressing force
    accounts_energy = True  # and friction, dashpot and strain energy
    pair_kernel = pair_kernel
    wall_kernel = wall_kernel
    pair_forces = pair_forces
    wall_forces = wall_forces
