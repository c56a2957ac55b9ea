"""A minimal third-party contact model: frictionless linear spring (no core changes)."""

import numba
import numpy as np
from pydantic import BaseModel, ConfigDict

from dem_core.config import pjit
from dem_core.kernels.pairs import STAT_ACTIVE, STAT_FORCE_SUM, add_pair_force, sphere_pair


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    stiffness: float


@pjit
def pair_kernel(contacts, particles, table, model_of, model_id, dt, out):
    pi_, pj_, chunks = contacts.pair_i, contacts.pair_j, contacts.chunks
    pos, rad, grp = particles.position, particles.radius, particles.group
    force, torque, stats = out.force, out.torque, out.stats
    for t in numba.prange(chunks.shape[0] - 1):
        for k in range(chunks[t], chunks[t + 1]):
            i = pi_[k]
            j = pj_[k]
            if model_of[grp[i], grp[j]] != model_id:
                continue
            ov, nx, ny, nz = sphere_pair(pos, rad, i, j)
            if ov <= 0.0:
                continue
            f = table[grp[i], grp[j], 0] * ov
            add_pair_force(force, torque, t, i, j, -f * nx, -f * ny, -f * nz, 0.0, 0.0, nx, ny, nz)
            stats[t, STAT_FORCE_SUM] += f
            stats[t, STAT_ACTIVE] += 1.0


class DemoLaw:
    name = "demo_hertz_free"
    Params = Params
    history_width = 0
    n_coefficients = 1
    pair_kernel = pair_kernel
    wall_kernel = None

    @staticmethod
    def pack(p):
        return np.array([p.stiffness])

    @staticmethod
    def stiffness(row, r_i, r_j):
        return row[0], 0.0, 0.0, 0.0


class Broken:
    name = "demo_broken"
    Params = Params
    # history_width, pack, stiffness, pair_kernel ... missing
