"""A minimal third-party contact model: frictionless linear spring (no core changes)."""

import numba
import numpy as np
from pydantic import BaseModel, ConfigDict

from dem_core.config import pjit
from dem_core.kernels.pairs import STAT_ACTIVE, STAT_FORCE_SUM, add_pair_force, sphere_pair
from dem_core.kernels.walls import wall_gap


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


@pjit
def silent_wall_kernel(contacts, particles, walls, table, model_of, model_id, dt, out):
    """A frictionless wall spring that forgets to report its stiffness to the wall."""
    wl, pl, chunks = contacts.wall, contacts.particle, contacts.chunks
    pos, rad, grp = particles.position, particles.radius, particles.group
    kind, point, axis, wrad, ext, wgrp = (walls.kind, walls.point, walls.axis, walls.radius,
                                          walls.extent, walls.group)
    force, wforce, stats = out.force, out.wall_force, out.stats
    for t in numba.prange(chunks.shape[0] - 1):
        for k in range(chunks[t], chunks[t + 1]):
            w = wl[k]
            i = pl[k]
            if model_of[grp[i], wgrp[w]] != model_id:
                continue
            gap, nx, ny, nz = wall_gap(kind[w], point[w], axis[w], wrad[w], ext[w],
                                       pos[i, 0], pos[i, 1], pos[i, 2], rad[i])
            if gap >= 0.0:
                continue
            f = table[grp[i], wgrp[w], 0] * gap  # pushes the particle away from the wall
            force[t, i, 0] += f * nx
            force[t, i, 1] += f * ny
            force[t, i, 2] += f * nz
            wforce[t, w, 0] -= f * nx
            wforce[t, w, 1] -= f * ny
            wforce[t, w, 2] -= f * nz
            stats[t, STAT_FORCE_SUM] -= f
            stats[t, STAT_ACTIVE] += 1.0


class DemoLaw:
    name = "demo_hertz_free"
    Params = Params
    history_width = 0
    n_coefficients = 1
    pair_kernel = pair_kernel
    wall_kernel = None
    example = {"stiffness": 1.0e4}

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


class SilentWall(DemoLaw):
    """Says its wall kernel reports the wall stiffness, but does not: the contract test
    must find it out."""

    name = "demo_silent_wall"
    wall_kernel = silent_wall_kernel
    provides_wall_stiffness = True


class QuietWall(DemoLaw):
    """Says honestly that it does not report the wall stiffness: servo walls refuse it."""

    name = "demo_quiet_wall"
    wall_kernel = silent_wall_kernel
    provides_wall_stiffness = False


class UndeclaredWall(DemoLaw):
    """A wall kernel and no word about the wall stiffness: refused when loaded."""

    name = "demo_undeclared_wall"
    wall_kernel = silent_wall_kernel
