"""Wall geometry (rigid walls): signed gap and contact normal for a sphere.

Kinds (``wall_kind``):

* ``PLANE`` (0): infinite half-space; ``point`` on the plane, ``axis`` the unit normal
  pointing into the domain (particles live on the positive side).
* ``DISK`` (1): finite plate of radius ``extent`` centred at ``point`` with unit normal
  ``axis``; contacts on both faces and the rim (closest point on the disk).
* removed walls have kind -1 and never touch anything.
* ``CYLINDER`` (2): particles inside a cylinder of radius ``radius`` around the axis
  through ``point`` along unit ``axis``; ``extent`` is the half length (``inf``: endless).
  A negative ``radius`` -R is a solid cylinder of radius R with the particles *outside*
  (a rigid core, e.g. inside a membrane).

``wall_gap`` returns ``(gap, nx, ny, nz)``: gap = distance from the sphere surface to the
wall [m] (negative: overlap), n = unit normal from the sphere centre towards the wall.
"""

from __future__ import annotations

import math

import numpy as np

from dem_core.config import jit

PLANE = 0
DISK = 1
CYLINDER = 2
KIND_NAMES = {"plane": PLANE, "disk": DISK, "cylinder": CYLINDER}


@jit(inline="always")
def wall_gap(kind, point, axis, wall_radius, extent, x, y, z, r):
    if kind < 0:  # removed wall
        return math.inf, 0.0, 0.0, 1.0
    dx = x - point[0]
    dy = y - point[1]
    dz = z - point[2]
    ax = axis[0]
    ay = axis[1]
    az = axis[2]
    d = dx * ax + dy * ay + dz * az
    if kind == PLANE:
        return d - r, -ax, -ay, -az
    if kind == DISK:
        ux = dx - d * ax
        uy = dy - d * ay
        uz = dz - d * az
        u = math.sqrt(ux * ux + uy * uy + uz * uz)
        if u > extent:
            s = extent / u
            ux *= s
            uy *= s
            uz *= s
        # vector from the closest point on the disk to the sphere centre
        vx = dx - ux
        vy = dy - uy
        vz = dz - uz
        dist = math.sqrt(vx * vx + vy * vy + vz * vz)
        if dist == 0.0:
            return -r, -ax, -ay, -az
        return dist - r, -vx / dist, -vy / dist, -vz / dist
    # cylinder (particles inside)
    if abs(d) > extent:
        return math.inf, 0.0, 0.0, 1.0
    rx = dx - d * ax
    ry = dy - d * ay
    rz = dz - d * az
    rho = math.sqrt(rx * rx + ry * ry + rz * rz)
    if wall_radius < 0.0:  # solid core of radius -wall_radius, particles outside
        if rho == 0.0:
            return wall_radius - r, 1.0, 0.0, 0.0
        return rho + wall_radius - r, -rx / rho, -ry / rho, -rz / rho
    if rho == 0.0:
        return wall_radius - r, 1.0, 0.0, 0.0
    return wall_radius - rho - r, rx / rho, ry / rho, rz / rho


@jit
def pair_gaps(wall, particle, count, kind, point, axis, wall_radius, extent, position, radius):
    """Gap [m] of each of the first ``count`` (wall, particle) pairs (diagnostics)."""
    out = np.empty(count)
    for k in range(count):
        w = wall[k]
        p = particle[k]
        out[k] = wall_gap(kind[w], point[w], axis[w], wall_radius[w], extent[w],
                          position[p, 0], position[p, 1], position[p, 2], radius[p])[0]
    return out


@jit
def wall_normals(wall, particle, kind, point, axis, wall_radius, extent, position, radius):
    """(gap [m], unit normal particle -> wall) of each (wall, particle) pair."""
    n = wall.shape[0]
    gaps = np.empty(n)
    normals = np.empty((n, 3))
    for k in range(n):
        w = wall[k]
        p = particle[k]
        g, nx, ny, nz = wall_gap(kind[w], point[w], axis[w], wall_radius[w], extent[w],
                                 position[p, 0], position[p, 1], position[p, 2], radius[p])
        gaps[k] = g
        normals[k, 0] = nx
        normals[k, 1] = ny
        normals[k, 2] = nz
    return gaps, normals
