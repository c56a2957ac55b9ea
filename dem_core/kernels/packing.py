"""Random non-overlapping fills (random sequential addition on a cell grid)."""

from __future__ import annotations

import math

import numpy as np

from dem_core.config import jit


@jit
def random_fill(radii, lo, hi, cylinder, cx, cy, cyl_radius, seed, attempts_per_sphere):
    """Place spheres of the given radii (placed in the order given; pass them largest
    first) at uniformly random, non-overlapping positions inside the box ``lo..hi``
    [m], or inside the vertical cylinder of radius ``cyl_radius`` about (cx, cy) between
    ``lo[2]`` and ``hi[2]`` when ``cylinder``.  Returns (positions, number placed); stops
    at the first sphere that finds no room in ``attempts_per_sphere`` tries."""
    np.random.seed(seed)
    n = radii.shape[0]
    rmax = radii.max()
    cell = 2.0 * rmax
    dims = np.empty(3, dtype=np.int64)
    for d in range(3):
        dims[d] = max(1, int(math.ceil((hi[d] - lo[d]) / cell)))
    ncell = dims[0] * dims[1] * dims[2]
    # capacity per cell: the most spheres of the smallest radius a cell can hold
    rmin = radii.min()
    cap = int(min(n, max(8, math.ceil(8.0 * (rmax / rmin) ** 3))))
    count = np.zeros(ncell, dtype=np.int64)
    items = np.empty((ncell, cap), dtype=np.int64)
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
            ix = min(dims[0] - 1, max(0, int((x - lo[0]) / cell)))
            iy = min(dims[1] - 1, max(0, int((y - lo[1]) / cell)))
            iz = min(dims[2] - 1, max(0, int((z - lo[2]) / cell)))
            ok = True
            for a in range(max(0, ix - 1), min(dims[0], ix + 2)):
                for b in range(max(0, iy - 1), min(dims[1], iy + 2)):
                    for c in range(max(0, iz - 1), min(dims[2], iz + 2)):
                        cid = a + dims[0] * (b + dims[1] * c)
                        for s in range(count[cid]):
                            j = items[cid, s]
                            dx = pos[j, 0] - x
                            dy = pos[j, 1] - y
                            dz = pos[j, 2] - z
                            rs = radii[j] + r
                            if dx * dx + dy * dy + dz * dz < rs * rs:
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                cid = ix + dims[0] * (iy + dims[1] * iz)
                if count[cid] >= cap:
                    continue
                pos[k, 0] = x
                pos[k, 1] = y
                pos[k, 2] = z
                items[cid, count[cid]] = k
                count[cid] += 1
                placed = True
                break
        if not placed:
            return pos[:k], k
    return pos, n
