"""Contact tables: the Verlet neighbour lists of particle pairs and particle-wall pairs,
with the history each contact carries, and the broad phase that builds them."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dem_core.kernels import neighbors as kn
from dem_core.kernels.integrate import even_chunks
from dem_core.kernels.pairs import PairView, WallPairView


class PairTable(NamedTuple):
    """Particle pairs within the skin, CSR by the first particle: row i holds entries
    ``row_start[i]:row_start[i + 1]`` with ``pair_i == i`` and ascending ``pair_j``.
    Arrays are capacities; the first ``ContactTables.n_pairs`` entries are used."""

    row_start: np.ndarray  # (n + 1,) int64
    pair_i: np.ndarray  # (capacity,) int32
    pair_j: np.ndarray  # (capacity,) int32
    hist: np.ndarray  # (capacity, history width): the contact law's history

    @classmethod
    def empty(cls, capacity: int, width: int) -> PairTable:
        return cls(np.zeros(1, dtype=np.int64), np.zeros(capacity, dtype=np.int32),
                   np.zeros(capacity, dtype=np.int32), np.zeros((capacity, width)))


class WallPairTable(NamedTuple):
    """Particle-wall pairs within the skin, sorted by particle; the first
    ``ContactTables.n_wall_pairs`` entries are used."""

    wall: np.ndarray  # (capacity,) int32
    particle: np.ndarray  # (capacity,) int32
    hist: np.ndarray  # (capacity, history width)

    @classmethod
    def empty(cls, capacity: int, width: int) -> WallPairTable:
        return cls(np.zeros(capacity, dtype=np.int32), np.zeros(capacity, dtype=np.int32),
                   np.zeros((capacity, width)))


class ContactTables:
    """Double-buffered contact tables: a neighbour build fills the spare table and
    carries the history of every pair that stays over from the current one (both are
    sorted, so this is a merge), then swaps them.

    Broad phase: spheres are hashed on a grid per radius level
    (:func:`dem_core.kernels.neighbors.assign_levels`); a scene with clumps hashes the
    bodies' bounding spheres first and then tests the pebbles of near body pairs.
    ``skin`` [m] is the Verlet skin; ``threads`` the number of work chunks.
    """

    #: cost of an overlapping pair (contact law) relative to a pair only tested for
    #: distance, for splitting the pair table among threads (measured on P1: ~40 vs ~3 ns)
    CONTACT_WORK = 12

    def __init__(self, state, threads: int, skin: float, history_width: int):
        n = state.n_particles
        self.threads, self.skin, self.history_width = int(threads), float(skin), int(history_width)
        self.setup_broad_phase(state)
        self.scratch = np.zeros((n, 16), dtype=np.int32)
        self.row_count = np.zeros(n, dtype=np.int64)
        self.row_touch = np.zeros(n, dtype=np.int64)
        H = self.history_width
        self.tables = [PairTable.empty(max(16, 4 * n), H), PairTable.empty(max(16, 4 * n), H)]
        self.wall_tables = [WallPairTable.empty(max(16, n // 4), H),
                            WallPairTable.empty(max(16, n // 4), H)]
        self.cur = self.wall_cur = 0
        self.n_pairs = self.n_wall_pairs = self.n_rebuilds = 0
        self.pair_chunks = np.zeros(threads + 1, dtype=np.int64)
        self.wall_pair_chunks = np.zeros(threads + 1, dtype=np.int64)

    @property
    def pairs(self) -> PairTable:
        """The current particle-pair table."""
        return self.tables[self.cur]

    @property
    def wall_pairs(self) -> WallPairTable:
        """The current particle-wall table."""
        return self.wall_tables[self.wall_cur]

    def setup_broad_phase(self, state) -> None:
        """Radius levels; for scenes with clumps the bodies' bounding spheres too."""
        st, T = state, self.threads
        self.row_chunks = even_chunks(st.n_particles, T)
        self.body_path = bool(np.any(np.diff(st.body_start) > 1))
        if self.body_path:
            reach = np.linalg.norm(st.offset, axis=1) + st.radius
            self.body_reach = np.maximum.reduceat(reach, st.body_start[:-1].astype(np.int64))
            self.body_level, self.body_level_rmax = kn.assign_levels(self.body_reach)
            nb = st.n_bodies
            self.body_chunks = even_chunks(nb, T)
            self.body_scratch = np.zeros((nb, 16), dtype=np.int32)
            self.body_row_count = np.zeros(nb, dtype=np.int64)
            self.body_row_touch = np.zeros(nb, dtype=np.int64)
            self.body_ids = np.arange(nb, dtype=np.int32)
            self.no_bonds = np.zeros(nb + 1, dtype=np.int64)
        self.level, self.level_rmax = kn.assign_levels(st.radius)

    def grow(self, state, n_old: int) -> None:
        """Particles were appended: per-particle buffers grow, the tables are kept (the
        new particles' rows are empty until the next build)."""
        n = state.n_particles
        was_body_path = self.body_path
        self.setup_broad_phase(state)
        if self.body_path != was_body_path:
            raise ValueError("adding clumps to a running scene of spheres (or the reverse) "
                             "is not supported yet: add them before the first step")
        self.scratch = np.zeros((n, self.scratch.shape[1]), dtype=np.int32)
        self.row_count = np.r_[self.row_count, np.zeros(n - n_old, dtype=np.int64)]
        self.row_touch = np.r_[self.row_touch, np.zeros(n - n_old, dtype=np.int64)]
        for k, tab in enumerate(self.tables):
            rs = tab.row_start
            if rs.shape[0] == n_old + 1:
                rs = np.r_[rs, np.full(n - n_old, rs[-1], dtype=np.int64)]
                self.tables[k] = tab._replace(row_start=rs)

    def shrink(self, n: int) -> None:
        """Keep only particles ``0..n-1`` (the last ones were taken out): their pairs and
        history stay, every pair with a dropped particle goes; per-particle buffers are
        cut to ``n`` (:meth:`grow` follows when new particles come after them)."""
        t = self.pairs
        m = self.n_pairs
        keep = np.flatnonzero((t.pair_i[:m] < n) & (t.pair_j[:m] < n))
        i, j, h = t.pair_i[keep], t.pair_j[keep], t.hist[keep]
        t.pair_i[:len(keep)], t.pair_j[:len(keep)], t.hist[:len(keep)] = i, j, h
        rs = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(i, minlength=n)[:n], out=rs[1:])
        self.tables[self.cur] = t._replace(row_start=rs)
        self.n_pairs = len(keep)
        w = self.wall_pairs
        c = self.n_wall_pairs
        keep = np.flatnonzero(w.particle[:c] < n)
        w.wall[:len(keep)], w.particle[:len(keep)], w.hist[:len(keep)] = \
            w.wall[keep], w.particle[keep], w.hist[keep]
        self.n_wall_pairs = len(keep)
        self.row_count, self.row_touch = self.row_count[:n].copy(), self.row_touch[:n].copy()
        self.scratch = self.scratch[:n].copy()
        other = self.tables[1 - self.cur]
        self.tables[1 - self.cur] = other._replace(row_start=np.zeros(1, dtype=np.int64))

    # ------------------------------------------------------------------ building
    def rebuild(self, state, walls, bond_start: np.ndarray, bond_partner: np.ndarray) -> None:
        """New tables from the current positions (history carried over)."""
        st, T = state, self.threads
        n = st.n_particles
        if self.body_path:
            self._fill_rows_bodies(st, bond_start, bond_partner)
        else:
            level_cell = 2.0 * self.level_rmax + self.skin
            bucket_start, bucket_item, table_offset, grid = kn.build_hash(
                st.position, self.level, level_cell, self.level_rmax.shape[0], self.row_chunks)
            while True:
                longest = kn.fill_rows(st.position, st.radius, self.level, st.body, level_cell,
                                       table_offset, grid, bucket_start, bucket_item, bond_start,
                                       bond_partner, self.skin, self.row_chunks, self.scratch,
                                       self.row_count, self.row_touch)
                if longest <= self.scratch.shape[1]:
                    break
                self.scratch = np.zeros((n, int(longest * 1.25) + 4), dtype=np.int32)
        old, new = self.tables[self.cur], self.tables[1 - self.cur]
        total = int(self.row_count.sum())
        if total > new.pair_i.shape[0]:
            new = PairTable.empty(int(total * 1.3) + 16, self.history_width)
        if new.row_start.shape[0] != n + 1:
            new = new._replace(row_start=np.zeros(n + 1, dtype=np.int64))
        self.tables[1 - self.cur] = new
        np.cumsum(self.row_count, out=new.row_start[1:])
        old_rs = old.row_start if old.row_start.shape[0] == n + 1 else np.zeros(n + 1, dtype=np.int64)
        kn.compact_and_merge(self.scratch, self.row_count, new.row_start, new.pair_i, new.pair_j,
                             new.hist, old_rs, old.pair_j, old.hist, self.row_chunks)
        self.cur = 1 - self.cur
        self.n_pairs = total
        self.pair_chunks = self._split_rows(new.row_start)
        # walls
        wold, wnew = self.wall_tables[self.wall_cur], self.wall_tables[1 - self.wall_cur]
        counts = np.zeros(T, dtype=np.int64)
        kn.count_wall_candidates(st.position, st.radius, walls.kind, walls.point, walls.axis,
                                 walls.radius, walls.extent, self.skin, self.row_chunks, counts)
        offsets = np.zeros(T + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        cnt = int(offsets[-1])
        if cnt > wnew.wall.shape[0]:
            wnew = self.wall_tables[1 - self.wall_cur] = WallPairTable.empty(
                int(cnt * 1.3) + 16, self.history_width)
        kn.fill_wall_list(st.position, st.radius, walls.kind, walls.point, walls.axis,
                          walls.radius, walls.extent, self.skin, self.row_chunks, offsets,
                          wnew.wall, wnew.particle, wnew.hist, wold.wall, wold.particle,
                          self.n_wall_pairs, wold.hist)
        self.wall_cur = 1 - self.wall_cur
        self.n_wall_pairs = cnt
        # wall pairs are sorted by particle: an even split by count gives each thread one
        # index range of particles and its share of the work (the wall kernel is a parallel
        # loop of its own; cutting where the pair rows are cut left every wall pair to one
        # thread in a scene without particle pairs, e.g. a membrane on a rigid core)
        self.wall_pair_chunks = offsets if T == 1 else even_chunks(cnt, T)
        st.reference_position[:] = st.position
        walls.displacement[:] = 0.0
        self.n_rebuilds += 1

    def _fill_rows_bodies(self, st, bond_start, bond_partner) -> None:
        """Candidate rows of a scene with clumps: body pairs by their bounding spheres,
        then pebble pairs between the near sides of each body pair."""
        nb = st.n_bodies
        level_cell = 2.0 * self.body_level_rmax + self.skin
        bucket_start, bucket_item, table_offset, grid = kn.build_hash(
            st.body_position, self.body_level, level_cell, self.body_level_rmax.shape[0],
            self.body_chunks)
        while True:
            longest = kn.fill_rows(st.body_position, self.body_reach, self.body_level,
                                   self.body_ids, level_cell, table_offset, grid, bucket_start,
                                   bucket_item, self.no_bonds, self.body_ids, self.skin,
                                   self.body_chunks, self.body_scratch, self.body_row_count,
                                   self.body_row_touch)
            if longest <= self.body_scratch.shape[1]:
                break
            self.body_scratch = np.zeros((nb, int(longest * 1.25) + 4), dtype=np.int32)
        while True:
            longest = kn.fill_rows_from_bodies(
                self.body_scratch, self.body_row_count, st.body_start, st.position, st.radius,
                st.body_position, self.body_reach, bond_start, bond_partner, self.skin,
                self.scratch, self.row_count, self.row_touch)
            if longest <= self.scratch.shape[1]:
                break
            self.scratch = np.zeros((st.n_particles, int(longest * 1.25) + 4), dtype=np.int32)

    def _split_rows(self, row_start: np.ndarray) -> np.ndarray:
        """Thread chunks of the pair table, cut at row boundaries where the work (pairs
        plus ``CONTACT_WORK`` per overlapping pair) is even.  A packed bed next to a
        falling cloud has the same pair count per particle but far more contacts."""
        T = self.threads
        total = int(row_start[-1])
        if T == 1:
            return np.array([0, total], dtype=np.int64)
        work = np.cumsum(self.row_count + self.CONTACT_WORK * self.row_touch)
        cut_rows = np.searchsorted(work, work[-1] * np.arange(1, T) / T, side="right")
        return np.concatenate([[0], row_start[cut_rows], [total]]).astype(np.int64)

    # ------------------------------------------------------------------ reading
    def buffer_ranges(self, n: int, bonds) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the index range of particles each thread's force buffer can receive,
        the union over the pair, wall-pair and bond lists of what its chunk holds."""
        T = self.threads
        lo = np.full(T, n, dtype=np.int64)
        hi = np.zeros(T, dtype=np.int64)
        tab, wt = self.pairs, self.wall_pairs
        lists = [(self.pair_chunks, (tab.pair_i, tab.pair_j)),
                 (self.wall_pair_chunks, (wt.particle,))]
        lists += [(b.chunks, (b.pairs[:, 0], b.pairs[:, 1])) for b in bonds]
        for chunks, arrays in lists:
            for t in range(T):
                a, c = chunks[t], chunks[t + 1]
                if c > a:
                    for arr in arrays:
                        seg = arr[a:c]
                        lo[t] = min(lo[t], int(seg.min()))
                        hi[t] = max(hi[t], int(seg.max()) + 1)
        return lo, hi

    def views(self) -> tuple[PairView, WallPairView]:
        """The current tables as the contact kernels read them."""
        tab, wt = self.pairs, self.wall_pairs
        return (PairView(tab.pair_i, tab.pair_j, tab.hist, self.pair_chunks),
                WallPairView(wt.wall, wt.particle, wt.hist, self.wall_pair_chunks))

    def particle_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pair_i, pair_j, history) of the used part of the pair table (views)."""
        tab, k = self.pairs, self.n_pairs
        return tab.pair_i[:k], tab.pair_j[:k], tab.hist[:k]

    def particle_wall_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(wall, particle, history) of the used part of the wall-pair table (views)."""
        wt, k = self.wall_pairs, self.n_wall_pairs
        return wt.wall[:k], wt.particle[:k], wt.hist[:k]

    def nbytes(self) -> tuple[int, int]:
        """(bytes of the contact tables, bytes of the broad phase)."""
        tabs = sum(a.nbytes for t in self.tables + self.wall_tables for a in t)
        return tabs, self.scratch.nbytes + self.row_count.nbytes + self.level.nbytes

    # ------------------------------------------------------------------ checkpoints
    SCALARS = ("n_pairs", "n_wall_pairs", "n_rebuilds")

    def widen(self, width: int) -> None:
        """Keep ``width`` history values per contact from now on (the energy account's
        extra ones): existing values kept, the new columns zero."""
        if width <= self.history_width:
            return

        def wider(h):
            out = np.zeros((h.shape[0], width))
            out[:, :h.shape[1]] = h
            return out

        self.tables = [t._replace(hist=wider(t.hist)) for t in self.tables]
        self.wall_tables = [t._replace(hist=wider(t.hist)) for t in self.wall_tables]
        self.history_width = int(width)

    def state(self) -> dict[str, np.ndarray]:
        """What the next step reads: the used parts of the current tables, the thread
        splits and the row statistics the next split is cut by."""
        i, j, h = self.particle_pairs()
        w, p, wh = self.particle_wall_pairs()
        out = dict(row_start=self.pairs.row_start, pair_i=i, pair_j=j, hist=h, wall=w,
                   particle=p, wall_hist=wh, pair_chunks=self.pair_chunks,
                   wall_pair_chunks=self.wall_pair_chunks, row_count=self.row_count,
                   row_touch=self.row_touch, row_chunks=self.row_chunks)
        out.update({k: np.int64(getattr(self, k)) for k in self.SCALARS})
        return out

    def load_state(self, d: dict[str, np.ndarray]) -> None:
        for k in self.SCALARS:
            setattr(self, k, int(d[k]))
        for k in ("pair_chunks", "wall_pair_chunks", "row_count", "row_touch", "row_chunks"):
            setattr(self, k, np.array(d[k], dtype=np.int64))
        n, c, H = self.n_pairs, self.n_wall_pairs, self.history_width
        tab = self.pairs
        if tab.pair_i.shape[0] < n:
            tab = PairTable.empty(int(n * 1.3) + 16, H)
        tab = self.tables[self.cur] = tab._replace(row_start=np.array(d["row_start"], np.int64))
        w = min(H, d["hist"].shape[1])  # (a checkpoint without the energy account's columns)
        tab.pair_i[:n], tab.pair_j[:n], tab.hist[:n, :w] = d["pair_i"], d["pair_j"], d["hist"][:, :w]
        wt = self.wall_pairs
        if wt.wall.shape[0] < c:
            wt = self.wall_tables[self.wall_cur] = WallPairTable.empty(int(c * 1.3) + 16, H)
        wt.wall[:c], wt.particle[:c], wt.hist[:c, :w] = d["wall"], d["particle"], d["wall_hist"][:, :w]
