"""Broad phase: multi-level spatial hash with a Verlet skin, and the contact table.

Levels
    Particles are put in *levels* by radius (a level spans at most a factor
    ``LEVEL_RATIO`` in radius). Level ``l`` is bucketed on cells of size ``2 rmax_l +
    skin``: a dense grid over its bounding box when that is compact, else the same
    linear cell index wrapped on a power-of-two table (see :func:`_cell_key`). A
    particle searches, in its own level and in every coarser level, the cells within its
    reach there (``r_i + rmax_l + skin``); a cell is always at least as large as that
    reach, so these are at most the 27 around it, and 8 when a small particle looks into
    a much coarser level. A pair is found exactly once: in its own level by the lower
    index, across levels by the smaller particle (its *owner*). So the cost per particle
    does not depend on the size ratio (a membrane bead of 1.25 mm never scans the cells
    of a 25 mm pebble's neighbourhood, and vice versa).

Contact table
    The candidate pairs (centre distance below ``r_i + r_j + skin``) are stored in CSR
    order: row ``i`` (the owner) holds its partners ``j`` sorted ascending.  Each pair has
    a history row (``hist[k, :]``, e.g. the tangential spring).  At a rebuild the new rows
    are merged with the old ones (both sorted) so that history survives; a pair that
    leaves the list loses its history, as it must (it was farther apart than the skin).

Pairs inside one body, and bonded pairs, are skipped when the rows are filled.
"""

from __future__ import annotations

import numba
import numpy as np

from dem_core.config import jit, pjit
from dem_core.kernels.walls import wall_gap

LEVEL_RATIO = 2.0


def assign_levels(radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group particles into radius levels (finest first).

    Returns ``level`` (n,) int32 and ``level_rmax`` (L,) [m].
    """
    r = np.asarray(radius, dtype=np.float64)
    uniq = np.unique(r)
    bounds = [uniq[0]]
    for v in uniq:
        if v > LEVEL_RATIO * bounds[-1]:
            bounds.append(v)
    lo = np.array(bounds)
    level = (np.searchsorted(lo, r, side="right") - 1).astype(np.int32)
    rmax = np.array([r[level == k].max() for k in range(len(lo))])
    return level, rmax


#: a level is hashed on a dense grid over its bounding box when that grid has at most this
#: many cells per particle (plus DENSE_SLACK); otherwise on a wrapped table of 2^k >= 2 n
DENSE_CELLS_PER_PARTICLE = 4
DENSE_SLACK = 64


#: cell coordinates are kept within +-2^50 (a finite, representable int64 whatever the
#: position: NaN, infinity or 1e300 m land in cell 0, where the distance tests reject them)
_CELL_LIMIT = float(2**50)


@jit(inline="always")
def _cell(x, c):
    """Cell coordinate of position component ``x`` [m] on cells of size ``c`` [m]."""
    v = np.floor(x / c)  # a float (math.floor would convert NaN to an integer first)
    if not (-_CELL_LIMIT < v < _CELL_LIMIT):
        return np.int64(0)
    return np.int64(v)


@jit(inline="always")
def _cell_key(ix, iy, iz, lv, grid, table_offset):
    """Bucket of cell (ix, iy, iz) of level ``lv``, or -1 for a cell outside a dense grid.

    The key is the cell's linear index in the level's bounding box, so that neighbouring
    cells are neighbouring buckets (a scattering hash costs ~3x more here: every lookup
    misses the cache).  A sparse level wraps that index on a power-of-two table;
    collisions only add candidates, which the distance test rejects.
    """
    ox = ix - grid[lv, 0]
    oy = iy - grid[lv, 1]
    oz = iz - grid[lv, 2]
    nx = grid[lv, 3]
    ny = grid[lv, 4]
    if grid[lv, 6]:
        if ox < 0 or oy < 0 or oz < 0 or ox >= nx or oy >= ny or oz >= grid[lv, 5]:
            return -1
        return table_offset[lv] + ox + nx * (oy + ny * oz)
    mask = table_offset[lv + 1] - table_offset[lv] - 1
    return table_offset[lv] + ((ox + nx * (oy + ny * oz)) & mask)


@pjit
def build_hash(position, level, level_cell, n_levels, chunks):
    """Bucket the particles of every level by cell (counting sort, so the particles of a
    bucket are in ascending index order and a bucket holds one level only).

    level_cell: (L,) cell size [m]; chunks: per-thread particle ranges (the bounding
    boxes and keys are computed in parallel, the counting sort is serial).  Returns
    ``bucket_start`` (n_buckets + 1,), ``bucket_item`` (n,), ``table_offset`` (L + 1,)
    and ``grid`` (L, 7): min cell (3), cell counts (3), dense flag.
    """
    n = position.shape[0]
    T = chunks.shape[0] - 1
    big = np.iinfo(np.int64).max
    lo = np.full((T, n_levels, 3), big, dtype=np.int64)
    hi = np.full((T, n_levels, 3), -big, dtype=np.int64)
    members = np.zeros((T, n_levels), dtype=np.int64)
    for t in numba.prange(T):
        # thread-local bounds, written once: per-particle updates of the shared arrays
        # would bounce one cache line between the cores (measured 8x slower on 2 threads)
        tlo = np.full((n_levels, 3), big, dtype=np.int64)
        thi = np.full((n_levels, 3), -big, dtype=np.int64)
        tm = np.zeros(n_levels, dtype=np.int64)
        for p in range(chunks[t], chunks[t + 1]):
            lv = level[p]
            c = level_cell[lv]
            tm[lv] += 1
            for d in range(3):
                v = _cell(position[p, d], c)
                if v < tlo[lv, d]:
                    tlo[lv, d] = v
                if v > thi[lv, d]:
                    thi[lv, d] = v
        for lv in range(n_levels):  # element-wise: a slice copy compiles numba's shape check
            members[t, lv] = tm[lv]
            for d in range(3):
                lo[t, lv, d] = tlo[lv, d]
                hi[t, lv, d] = thi[lv, d]
    grid = np.zeros((n_levels, 7), dtype=np.int64)
    table_offset = np.zeros(n_levels + 1, dtype=np.int64)
    for lv in range(n_levels):
        m = 0
        for t in range(T):
            m += members[t, lv]
        if m == 0:
            for d in range(3):
                grid[lv, 3 + d] = 1
            size = 16
        else:
            cells = 1.0
            for d in range(3):
                a = big
                b = -big
                for t in range(T):
                    a = min(a, lo[t, lv, d])
                    b = max(b, hi[t, lv, d])
                grid[lv, d] = a
                grid[lv, 3 + d] = b - a + 1
                cells *= b - a + 1
            if cells <= DENSE_CELLS_PER_PARTICLE * m + DENSE_SLACK:
                grid[lv, 6] = 1
                size = np.int64(cells)
            else:
                size = 16
                while size < 2 * m:
                    size *= 2
        table_offset[lv + 1] = table_offset[lv] + size
    key = np.empty(n, dtype=np.int64)
    for t in numba.prange(T):
        for p in range(chunks[t], chunks[t + 1]):
            lv = level[p]
            c = level_cell[lv]
            key[p] = _cell_key(_cell(position[p, 0], c), _cell(position[p, 1], c),
                               _cell(position[p, 2], c), lv, grid, table_offset)
    nb = table_offset[n_levels]
    count = np.zeros(nb + 1, dtype=np.int64)
    for p in range(n):
        count[key[p] + 1] += 1
    for k in range(nb):
        count[k + 1] += count[k]
    start = count[:-1].copy()
    item = np.empty(n, dtype=np.int32)
    for p in range(n):
        k = key[p]
        item[start[k]] = p
        start[k] += 1
    return count, item, table_offset, grid


@jit(inline="always")
def _is_bonded(i, j, bond_start, bond_partner):
    for k in range(bond_start[i], bond_start[i + 1]):
        if bond_partner[k] == j:
            return True
    return False


@pjit
def fill_rows(position, radius, level, body, level_cell, table_offset, grid,
              bucket_start, bucket_item, bond_start, bond_partner, skin, chunks,
              scratch, row_count, row_touch):
    """Find each owner's partners into ``scratch[i, :]`` (sorted, unique).

    ``row_count[i]`` is the number found; if it exceeds ``scratch.shape[1]`` the row was
    truncated and the caller must grow the scratch (returns the largest row length).
    ``row_touch[i]``: how many of them overlap now (they cost a contact law, the others
    only a distance test), used to split the table among threads by work.
    """
    n_levels = level_cell.shape[0]
    width = scratch.shape[1]
    longest = np.zeros(chunks.shape[0] - 1, dtype=np.int64)
    for t in numba.prange(chunks.shape[0] - 1):
        worst = 0
        for i in range(chunks[t], chunks[t + 1]):
            xi = position[i, 0]
            yi = position[i, 1]
            zi = position[i, 2]
            ri = radius[i]
            li = level[i]
            bi = body[i]
            has_bonds = bond_start[i + 1] > bond_start[i]
            cnt = 0
            touch = 0
            for lv in range(li, n_levels):
                c = level_cell[lv]
                # only the cells within reach: ri + rmax_lv + skin (rmax_lv = (c - skin)/2),
                # a hair wider for round-off; at most the 27 around i, and 8 when a bead
                # looks into the cells of a level much coarser than its own
                reach = (ri + 0.5 * (c + skin)) * (1.0 + 1e-9)
                x0 = _cell(xi - reach, c)
                y0 = _cell(yi - reach, c)
                z0 = _cell(zi - reach, c)
                x1 = _cell(xi + reach, c)
                y1 = _cell(yi + reach, c)
                z1 = _cell(zi + reach, c)
                for gz in range(z0, z1 + 1):
                    for gy in range(y0, y1 + 1):
                        for gx in range(x0, x1 + 1):
                            hb = _cell_key(gx, gy, gz, lv, grid, table_offset)
                            if hb < 0:
                                continue
                            s_beg = bucket_start[hb]
                            s_end = bucket_start[hb + 1]
                            if lv == li:
                                # a bucket holds one level, in ascending index order
                                # (counting sort): in the own level only j > i is wanted
                                while s_end > s_beg and bucket_item[s_end - 1] > i:
                                    s_end -= 1
                                lo = s_end
                                s_end = bucket_start[hb + 1]
                            else:
                                lo = s_beg
                            for s in range(lo, s_end):
                                j = bucket_item[s]
                                if body[j] == bi:
                                    continue
                                ex = position[j, 0] - xi
                                ey = position[j, 1] - yi
                                ez = position[j, 2] - zi
                                rs = ri + radius[j]
                                cut = rs + skin
                                e2 = ex * ex + ey * ey + ez * ez
                                if e2 >= cut * cut:
                                    continue
                                if has_bonds and _is_bonded(i, j, bond_start, bond_partner):
                                    continue
                                if cnt >= width:
                                    cnt += 1  # overflow: the caller grows the scratch
                                    continue
                                # insertion into the sorted row, skipping duplicates
                                # (two stencil cells may share a hash bucket)
                                pos = cnt
                                dup = False
                                while pos > 0 and scratch[i, pos - 1] >= j:
                                    if scratch[i, pos - 1] == j:
                                        dup = True
                                        break
                                    pos -= 1
                                if dup:
                                    continue
                                for q in range(cnt, pos, -1):
                                    scratch[i, q] = scratch[i, q - 1]
                                scratch[i, pos] = j
                                cnt += 1
                                if e2 < rs * rs:
                                    touch += 1
            row_count[i] = cnt
            row_touch[i] = touch
            if cnt > worst:
                worst = cnt
        longest[t] = worst
    return longest.max()


@pjit
def compact_and_merge(scratch, row_count, row_start, pair_i, pair_j, hist,
                      old_row_start, old_pair_j, old_hist, chunks):
    """Write the new CSR table from ``scratch`` and carry history over from the old one.

    ``row_start`` must already hold the prefix sum of ``row_count``.  Rows are merged
    independently (two sorted lists each), so the result does not depend on threads.
    """
    width = hist.shape[1]
    for t in numba.prange(chunks.shape[0] - 1):
        for i in range(chunks[t], chunks[t + 1]):
            k = row_start[i]
            o = old_row_start[i]
            o_end = old_row_start[i + 1]
            for s in range(row_count[i]):
                j = scratch[i, s]
                pair_i[k] = i
                pair_j[k] = j
                while o < o_end and old_pair_j[o] < j:
                    o += 1
                if o < o_end and old_pair_j[o] == j:
                    for h in range(width):
                        hist[k, h] = old_hist[o, h]
                    o += 1
                else:
                    for h in range(width):
                        hist[k, h] = 0.0
                k += 1


@pjit
def count_wall_candidates(position, radius, wall_kind, wall_point, wall_axis, wall_radius,
                          wall_extent, skin, chunks, counts):
    """Number of (particle, wall) candidates within ``skin`` per chunk of particles."""
    for t in numba.prange(chunks.shape[0] - 1):
        c = 0
        for p in range(chunks[t], chunks[t + 1]):
            for w in range(wall_kind.shape[0]):
                gap = wall_gap(wall_kind[w], wall_point[w], wall_axis[w], wall_radius[w],
                               wall_extent[w], position[p, 0], position[p, 1], position[p, 2],
                               radius[p])[0]
                if gap < skin:
                    c += 1
        counts[t] = c


@pjit
def fill_wall_list(position, radius, wall_kind, wall_point, wall_axis, wall_radius,
                   wall_extent, skin, chunks, offsets, out_wall, out_particle, hist, old_wall,
                   old_particle, old_count, old_hist):
    """Write the candidates sorted by (particle, wall) from ``offsets[t]`` on, carrying
    history over from the old list (also sorted by (particle, wall)).

    The test is :func:`count_wall_candidates`'s own (``gap < skin``, false for a NaN gap),
    and a chunk never writes past ``offsets[t + 1]``: whatever the positions, nothing is
    written outside the rows counted for it."""
    width = hist.shape[1]
    for t in numba.prange(chunks.shape[0] - 1):
        k = offsets[t]
        k_end = offsets[t + 1]
        o = np.searchsorted(old_particle[:old_count], chunks[t])
        for p in range(chunks[t], chunks[t + 1]):
            for w in range(wall_kind.shape[0]):
                gap = wall_gap(wall_kind[w], wall_point[w], wall_axis[w], wall_radius[w],
                               wall_extent[w], position[p, 0], position[p, 1], position[p, 2],
                               radius[p])[0]
                if not gap < skin or k >= k_end:
                    continue
                out_wall[k] = w
                out_particle[k] = p
                while o < old_count and (old_particle[o] < p or (old_particle[o] == p and old_wall[o] < w)):
                    o += 1
                if o < old_count and old_particle[o] == p and old_wall[o] == w:
                    for h in range(width):
                        hist[k, h] = old_hist[o, h]
                    o += 1
                else:
                    for h in range(width):
                        hist[k, h] = 0.0
                k += 1


@jit
def fill_rows_from_bodies(body_rows, body_row_count, body_start, position, radius,
                          body_position, body_reach, bond_start, bond_partner, skin,
                          scratch, row_count, row_touch):
    """Pebble pairs of scenes with multi-pebble bodies (clumps), from the body pairs.

    ``body_rows[A, :body_row_count[A]]`` are the bodies whose bounding spheres (centre of
    mass, ``body_reach`` = largest ``|offset| + r`` of the body's pebbles) come within
    ``skin`` of body A's (found by :func:`fill_rows` on the bounding spheres).  For each
    such pair only the pebbles of A within reach of B's sphere are tested against the
    pebbles of B within reach of A's: the pebbles of one clump never meet each other,
    and its far side is never scanned, so a clump costs what its surface costs.  Rows
    are owned by the lower pebble index and sorted (the pebble pairs of a body pair are
    unique); the outputs follow :func:`fill_rows` (returns the longest row).
    """
    nb = body_row_count.shape[0]
    width = scratch.shape[1]
    n = position.shape[0]
    for i in range(n):
        row_count[i] = 0
        row_touch[i] = 0
    most = 1
    for b in range(nb):
        most = max(most, body_start[b + 1] - body_start[b])
    near_a = np.empty(most, dtype=np.int64)
    near_b = np.empty(most, dtype=np.int64)
    for A in range(nb):
        xa = body_position[A, 0]
        ya = body_position[A, 1]
        za = body_position[A, 2]
        ra = body_reach[A]
        for k in range(body_row_count[A]):
            B = body_rows[A, k]
            xb = body_position[B, 0]
            yb = body_position[B, 1]
            zb = body_position[B, 2]
            rb = body_reach[B]
            na = 0
            for p in range(body_start[A], body_start[A + 1]):
                lim = rb + radius[p] + skin
                dx = position[p, 0] - xb
                dy = position[p, 1] - yb
                dz = position[p, 2] - zb
                if dx * dx + dy * dy + dz * dz < lim * lim:
                    near_a[na] = p
                    na += 1
            if na == 0:
                continue
            nbb = 0
            for q in range(body_start[B], body_start[B + 1]):
                lim = ra + radius[q] + skin
                dx = position[q, 0] - xa
                dy = position[q, 1] - ya
                dz = position[q, 2] - za
                if dx * dx + dy * dy + dz * dz < lim * lim:
                    near_b[nbb] = q
                    nbb += 1
            for s in range(na):
                p = near_a[s]
                xp = position[p, 0]
                yp = position[p, 1]
                zp = position[p, 2]
                rp = radius[p]
                for u in range(nbb):
                    q = near_b[u]
                    ex = position[q, 0] - xp
                    ey = position[q, 1] - yp
                    ez = position[q, 2] - zp
                    rs = rp + radius[q]
                    cut = rs + skin
                    e2 = ex * ex + ey * ey + ez * ez
                    if e2 >= cut * cut:
                        continue
                    i = min(p, q)
                    j = max(p, q)
                    if bond_start[i + 1] > bond_start[i] and _is_bonded(i, j, bond_start, bond_partner):
                        continue
                    c = row_count[i]
                    if c < width:
                        scratch[i, c] = j
                    row_count[i] = c + 1
                    if e2 < rs * rs:
                        row_touch[i] += 1
    longest = 0
    for i in range(n):
        c = row_count[i]
        if c > longest:
            longest = c
        if c > width:
            continue
        for s in range(1, c):  # insertion sort: rows are short
            v = scratch[i, s]
            m = s
            while m > 0 and scratch[i, m - 1] > v:
                scratch[i, m] = scratch[i, m - 1]
                m -= 1
            scratch[i, m] = v
    return longest
