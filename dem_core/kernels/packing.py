"""Random non-overlapping fills (random sequential addition on a cell grid)."""

from __future__ import annotations

import math

import numpy as np

from dem_core.config import jit


@jit(inline="always")
def _bucket(ix, iy, iz, mask):
    """Bucket of cell (ix, iy, iz) in a table of ``mask + 1`` buckets (collisions only add
    candidates, which the distance test rejects)."""
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)
    return h & mask


@jit
def random_fill(radii, lo, hi, cylinder, cx, cy, cyl_radius, seed, attempts_per_sphere):
    """Place spheres of the given radii (placed in the order given; pass them largest
    first) at uniformly random, non-overlapping positions inside the box ``lo..hi``
    [m], or inside the vertical cylinder of radius ``cyl_radius`` about (cx, cy) between
    ``lo[2]`` and ``hi[2]`` when ``cylinder``.  Returns (positions, number placed); stops
    at the first sphere that finds no room in ``attempts_per_sphere`` tries.

    The placed spheres are kept in a hashed grid of cells of the largest diameter, one
    linked list per bucket (memory O(count) whatever the box's size, so a sparse or a
    large box costs no more than a small one)."""
    np.random.seed(seed)
    n = radii.shape[0]
    rmax = radii.max()
    cell = 2.0 * rmax
    size = 1024
    while size < 2 * n:
        size *= 2
    mask = size - 1
    head = np.full(size, -1, dtype=np.int64)
    nxt = np.full(max(n, 1), -1, dtype=np.int64)
    pos = np.zeros((n, 3))
    for k in range(n):
        r = radii[k]
        placed = False
        for _ in range(attempts_per_sphere):
            if cylinder:
                # uniform over the disk of radius R - r
                rr = (cyl_radius - r) * math.sqrt(np.random.random())
                th = 2.0 * math.pi * np.random.random()
                x = cx + rr * math.cos(th)
                y = cy + rr * math.sin(th)
            else:
                x = lo[0] + r + (hi[0] - lo[0] - 2 * r) * np.random.random()
                y = lo[1] + r + (hi[1] - lo[1] - 2 * r) * np.random.random()
            z = lo[2] + r + (hi[2] - lo[2] - 2 * r) * np.random.random()
            ix = np.int64(math.floor((x - lo[0]) / cell))
            iy = np.int64(math.floor((y - lo[1]) / cell))
            iz = np.int64(math.floor((z - lo[2]) / cell))
            ok = True
            for a in range(ix - 1, ix + 2):
                for b in range(iy - 1, iy + 2):
                    for c in range(iz - 1, iz + 2):
                        j = head[_bucket(a, b, c, mask)]
                        while j >= 0:
                            dx = pos[j, 0] - x
                            dy = pos[j, 1] - y
                            dz = pos[j, 2] - z
                            rs = radii[j] + r
                            if dx * dx + dy * dy + dz * dz < rs * rs:
                                ok = False
                                break
                            j = nxt[j]
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[k, 0] = x
                pos[k, 1] = y
                pos[k, 2] = z
                h = _bucket(ix, iy, iz, mask)
                nxt[k] = head[h]
                head[h] = k
                placed = True
                break
        if not placed:
            return pos[:k], k
    return pos, n
