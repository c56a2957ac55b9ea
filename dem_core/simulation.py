"""The simulation: state, walls, contact models, hooks, and the stepping loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dem_core import registry
from dem_core.config import set_threads
from dem_core.kernels import integrate as ki
from dem_core.kernels import neighbors as kn
from dem_core.kernels.pairs import (
    N_CONTACT_STATS,
    ForceOutput,
    PairView,
    ParticleView,
    WallPairView,
    WallView,
)
from dem_core.kernels.walls import KIND_NAMES
from dem_core.monitor import ENERGY_CHECK_EVERY, Monitor, NumericalBlowUp  # noqa: F401 - re-exported
from dem_core.state import State
from dem_core.timestep import TimeStepTooLarge, choose_time_step, critical_time_step

HOOKS = ("pre_force", "post_force", "post_integrate")


@dataclass
class _Binding:
    model: object
    model_id: int
    #: [(between, packed row, Params)] in the order assigned: between = list of (g1, g2)
    #: or None (all); later entries override earlier ones
    pairs: list
    table: np.ndarray | None = None


@dataclass
class _BondSet:
    """A persistent list of bonded pairs under one model; every bond uses ``row``."""

    model: object
    pairs: np.ndarray  # (m, 2) int32, i < j
    hist: np.ndarray  # (m, history width)
    chunks: np.ndarray  # per-thread chunks of the bond list
    row: np.ndarray  # packed coefficients
    table: np.ndarray | None = None  # (G, G, n_coefficients), every entry = row
    model_of: np.ndarray | None = None  # (G, G) zeros: model id 0 owns every bond
    view: PairView | None = None


class Simulation:
    """A DEM scene and its stepping loop.

    Order of one step (:meth:`step`):

    1. neighbour list: rebuilt only when a pebble may have moved by more than half the
       Verlet skin (or a wall by the rest of it) since the last build; contact history
       is carried over by merging the sorted tables;
    2. ``pre_force`` hooks (boundary plugins); a hook that applies forces adds them to
       ``force_buf[0]`` / ``torque_buf[0]``;
    3. contact forces: for each contact model, its pair kernel over the particle pair
       table and its wall kernel over the particle-wall table; then each bond set's kernel
       over its persistent pair list (forces per thread, no races);
    4. ``post_force`` hooks (e.g. membrane pressure as nodal forces);
    5. body integration: per-body reduction, gravity, local damping, leapfrog,
       constraints, pebble placement (:func:`dem_core.kernels.integrate.integrate_bodies`);
    6. walls move by their velocity; resultants and statistics are reduced;
    7. monitor: a non-finite state, an overlap above ``max_overlap_ratio`` of the smaller
       radius, or a step longer than ``max_step_ratio`` radii stops the run with
       :class:`NumericalBlowUp` naming the step, the body and the quantity; every
       ``ENERGY_CHECK_EVERY`` steps, so does energy that grows in a scene nothing works on
       (a time step above the critical one, :func:`dem_core.monitor.check_energy`);
    8. ``post_integrate`` hooks (servo control, protocol bookkeeping).

    Python work per step is O(number of plugins); every loop over particles, contacts
    or bodies is a numba kernel over flat arrays.

    Parameters
    ----------
    state: the particles and bodies (:class:`~dem_core.state.State`).
    dt: time step [s]; ``None`` picks ``safety_factor * critical_time_step()``.
    gravity: acceleration vector [m/s^2].
    local_damping: Cundall local damping coefficient alpha [-] (0.5 in the paper).
    skin: Verlet skin [m]; default 0.2 x the median radius (for one size, 0.2 r; a skin
        tied to the smallest pebble of a polydisperse or clumped scene rebuilds the
        neighbour lists nearly every step once things move).
    threads: numba threads (results are reproducible for a fixed count).
    force_time_step: accept an explicit dt above the critical estimate.
    max_energy_gain: the monitor stops a *passive* run (no moving walls, no boundary
        forces, no prescribed motion) whose kinetic plus gravitational energy grows by
        more than this fraction of its energy scale (see :func:`dem_core.monitor.check_energy`) [-].
    record_body_forces: keep each body's net force and moment of the last step in
        ``state.body_force`` / ``state.body_torque`` [N, N m] (costs memory traffic every
        step, so off unless asked for; can be switched at any time).
    """

    def __init__(self, state: State, *, dt: float | None = None, gravity=(0.0, 0.0, 0.0),
                 local_damping: float = 0.0, skin: float | None = None,
                 threads: int | None = None, safety_factor: float = 0.25,
                 force_time_step: bool = False, max_overlap_ratio: float = 0.5,
                 max_step_ratio: float = 0.25, record_body_forces: bool = False,
                 max_energy_gain: float = 0.2):
        if not 0.0 <= local_damping < 1.0:
            raise ValueError(f"local_damping must be in [0, 1), got {local_damping}")
        if not np.all(np.isfinite(np.asarray(gravity, dtype=np.float64))):
            raise ValueError(f"gravity must be finite [m/s^2], got {gravity}")
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite time > 0 [s], got {dt}")
        state.check_finite()
        if not 0.0 < safety_factor <= 1.0:
            raise ValueError(f"safety_factor must be in (0, 1], got {safety_factor}")
        self.state = state
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(3).copy()
        self.local_damping = float(local_damping)
        self.skin = float(skin) if skin is not None else 0.2 * float(np.median(state.radius))
        if not (self.skin > 0.0 and math.isfinite(self.skin)):
            raise ValueError("skin must be a finite length > 0 [m]")
        self.threads = set_threads(threads)
        self.safety_factor = float(safety_factor)
        self.force_time_step = bool(force_time_step)
        self.max_overlap_ratio = float(max_overlap_ratio)
        self.max_step_ratio = float(max_step_ratio)
        self.record_body_forces = bool(record_body_forces)
        self.max_energy_gain = float(max_energy_gain)
        self.monitor = Monitor()  # the numerical monitor (dem_core.monitor)
        self._requested_dt = dt
        self.dt = float("nan")
        self.time = 0.0
        self.step_count = 0
        self.hooks: dict[str, list[Callable]] = {h: [] for h in HOOKS}
        self._bindings: list[_Binding] = []
        self._bonds: list[_BondSet] = []
        self._walls: dict[str, list] = {k: [] for k in
                                        ("kind", "point", "axis", "radius", "extent",
                                         "velocity", "radius_rate", "group")}
        self._prepared = False
        self.n_rebuilds = 0
        self.summary = np.zeros(ki.N_SUMMARY)

    # ------------------------------------------------------------------ set-up
    def add_wall(self, kind: str, point, axis, radius: float = 0.0, extent: float = math.inf,
                 group: int = 0, velocity=(0.0, 0.0, 0.0), radius_rate: float = 0.0,
                 outside: bool = False) -> int:
        """Add a rigid wall (see :mod:`dem_core.kernels.walls` for the shapes).

        point [m], axis (unit vector, normalised here), radius [m] (cylinder), extent [m]
        (disk radius or cylinder half length), velocity [m/s], radius_rate [m/s];
        ``outside``: a solid cylinder with the particles outside it (stored as radius -R).
        Returns the wall index.
        """
        if kind not in KIND_NAMES:
            raise ValueError(f"wall kind must be one of {sorted(KIND_NAMES)}, got {kind!r}")
        axis = np.asarray(axis, dtype=np.float64).reshape(3)
        point = np.asarray(point, dtype=np.float64).reshape(3)
        velocity = np.asarray(velocity, dtype=np.float64).reshape(3)
        for name, v in (("point", point), ("axis", axis), ("velocity", velocity),
                        ("radius", radius), ("radius_rate", radius_rate)):
            if not np.all(np.isfinite(v)):
                raise ValueError(f"wall {name} must be finite, got {v}")
        if math.isnan(extent) or not extent > 0:
            raise ValueError(f"wall extent must be > 0 [m] (infinite for an unbounded wall), got {extent}")
        na = np.linalg.norm(axis)
        if not na > 0:
            raise ValueError("wall axis must be a non-zero vector")
        if kind == "cylinder" and not (radius > 0 or (outside and radius > 0)):
            raise ValueError("a cylinder wall needs radius > 0 [m]")
        if outside:
            if kind != "cylinder":
                raise ValueError("outside=True is for cylinder walls (a solid core)")
            radius = -float(radius)
        if kind == "disk" and not (extent > 0 and math.isfinite(extent)):
            raise ValueError("a disk wall needs a finite extent (its radius) > 0 [m]")
        vals = dict(kind=KIND_NAMES[kind], point=point, axis=axis / na,
                    radius=float(radius), extent=float(extent),
                    velocity=velocity, radius_rate=float(radius_rate),
                    group=int(group))
        if self._prepared:
            self._append_wall_arrays(vals)
        else:
            for k, v in vals.items():
                self._walls[k].append(v)
        return self.n_walls - 1

    def remove_wall(self, index: int) -> None:
        """Deactivate a wall (indices of the other walls stay valid)."""
        if self._prepared:
            self.wall_kind[index] = -1
            self.wall_velocity[index] = 0.0
            self.wall_radius_rate[index] = 0.0
            self._needs_rebuild = True
        else:
            self._walls["kind"][index] = -1

    @property
    def n_walls(self) -> int:
        return self.wall_kind.shape[0] if self._prepared else len(self._walls["kind"])

    def add_contact_model(self, model, params, between=None) -> None:
        """Use contact ``model`` (a registered name or plugin object) for group pairs.

        params: dict or the model's ``Params``; between: list of (g1, g2) pairs, or
        ``None`` for every pair of groups present.
        """
        if isinstance(model, str):
            model = registry.load("contact_model", model)
        p = params if isinstance(params, model.Params) else model.Params(**params)
        row = np.asarray(model.pack(p), dtype=np.float64)
        binding = next((b for b in self._bindings if b.model is model), None)
        if binding is None:
            binding = _Binding(model, len(self._bindings), [])
            self._bindings.append(binding)
        binding.pairs.append((None if between is None else [tuple(x) for x in between], row, p))
        if self._prepared:
            # a running scene (e.g. a new friction between stages): repack the tables,
            # keep every contact and its history
            if model.history_width > self.history_width:
                raise ValueError(
                    f"contact model {model.name!r} needs {model.history_width} history values "
                    f"per contact but the running scene keeps {self.history_width}; add it "
                    f"before the first step")
            self._build_tables()

    def contact_params(self, g1: int, g2: int):
        """(model, Params) of the contact model between groups g1 and g2 (the latest
        assignment that covers the pair); ``None`` if no model covers it."""
        for b in reversed(self._bindings):
            for between, _row, p in reversed(b.pairs):
                if between is None or (g1, g2) in between or (g2, g1) in between:
                    return b.model, p
        return None

    def set_contact_params(self, g1: int, g2: int, **changes) -> None:
        """Change parameters of the model between groups g1 and g2, also on a running
        scene (contacts and their history kept), e.g. the friction lowered step by step
        in a sliding test: ``sim.set_contact_params(0, 1, friction_coefficient=0.4)``.
        The new values pass the model's own validation."""
        found = self.contact_params(g1, g2)
        if found is None:
            raise ValueError(f"no contact model covers groups {g1} and {g2}")
        model, p = found
        self.add_contact_model(model, model.Params(**{**p.model_dump(), **changes}),
                               between=[(g1, g2)])

    def add_bonds(self, model, params, pairs) -> int:
        """A persistent list of bonded pairs (i, j) under ``model``; bonded pairs never
        enter contact detection.  Works on a running scene too (contacts and their history
        are kept; a bonded pair that was a contact leaves the contact table at the next
        neighbour build).  Returns the bond-set index."""
        if isinstance(model, str):
            model = registry.load("contact_model", model)
        p = params if isinstance(params, model.Params) else model.Params(**params)
        pairs = np.asarray(pairs, dtype=np.int32)
        pairs = np.sort(pairs, axis=1)
        # sorted by i: each thread's chunk then touches one index range of the buffers
        pairs = np.ascontiguousarray(pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))])
        bs = _BondSet(model, pairs, np.zeros((len(pairs), max(1, model.history_width))),
                      ki.even_chunks(len(pairs), self.threads), np.asarray(model.pack(p), float))
        self._bonds.append(bs)
        if self._prepared:
            self._bind_bond_tables()
            self._build_bond_exclusion()
            self._needs_rebuild = True
            self.recheck_time_step()
        return len(self._bonds) - 1

    def _bind_bond_tables(self) -> None:
        G = self.n_groups
        for b in self._bonds:
            b.table = np.broadcast_to(b.row, (G, G, b.row.shape[0])).copy()
            b.model_of = np.zeros((G, G), dtype=np.int32)
            b.view = PairView(np.ascontiguousarray(b.pairs[:, 0]),
                              np.ascontiguousarray(b.pairs[:, 1]), b.hist, b.chunks)

    def add_spheres(self, position, radius, density: float, group: int = 0,
                    velocity=None) -> range:
        """Add free spheres to the scene, also while it runs (the membrane replacing a
        rigid cylinder, a new layer of a sample).  The new particles and bodies come after
        the existing ones, whose indices, state, contacts and history are unchanged.
        Returns the new particles' index range."""
        from dem_core.state import SceneBuilder

        b = SceneBuilder()
        b.add_spheres(position, radius, density=density, group=group, velocity=velocity)
        old = self.state
        self.state = State.concatenate(old, b.build())
        if self._prepared:
            self._grow(old.n_particles)
        return range(old.n_particles, self.state.n_particles)

    def _grow(self, n_old: int) -> None:
        """Re-size every per-particle buffer after particles were appended, keeping the
        contact tables (their rows for the new particles are empty until the next
        neighbour build, which carries the old history over)."""
        st = self.state
        n, T = st.n_particles, self.threads
        st.reference_position[n_old:] = st.position[n_old:]
        self._build_tables()
        self._bind_bond_tables()
        self.force_buf = np.zeros((T, n, 3))
        self.torque_buf = np.zeros((T, n, 3))
        self.body_chunks = ki.even_chunks(st.n_bodies, T)
        self.row_chunks = ki.even_chunks(n, T)
        self._build_bond_exclusion()
        was_body_path = self._body_path
        self._setup_broad_phase()
        if self._body_path != was_body_path:
            raise ValueError("adding clumps to a running scene of spheres (or the reverse) "
                             "is not supported yet: add them before the first step")
        self._scratch = np.zeros((n, self._scratch.shape[1]), dtype=np.int32)
        self._row_count = np.r_[self._row_count, np.zeros(n - n_old, dtype=np.int64)]
        self._row_touch = np.r_[self._row_touch, np.zeros(n - n_old, dtype=np.int64)]
        for tab in self._tab:
            rs = tab["row_start"]
            if rs.shape[0] == n_old + 1:
                tab["row_start"] = np.r_[rs, np.full(n - n_old, rs[-1], dtype=np.int64)]
        self._needs_rebuild = True
        self.recheck_time_step()
        self._make_views()

    def recheck_time_step(self) -> None:
        """After the scene changed (particles, bonds or stiffer contacts added): a new
        critical step; an automatic time step follows it down, an explicit one above it
        is refused (:class:`TimeStepTooLarge`)."""
        crit = self.critical_time_step()
        self.dt_critical = crit
        if self._requested_dt is None:
            self.dt = min(self.dt, self.safety_factor * crit)
        elif self.dt > crit and not self.force_time_step:
            raise TimeStepTooLarge(
                f"time step {self.dt:.4g} s is above the critical time step {crit:.4g} s of "
                "the scene with what was added; use a smaller dt")

    def add_hook(self, when: str, fn: Callable[[Simulation], None]) -> None:
        if when not in HOOKS:
            raise ValueError(f"hook must be one of {HOOKS}, got {when!r}")
        self.hooks[when].append(fn)
        if self._prepared and when in ("pre_force", "post_force"):
            self.buf_lo[0], self.buf_hi[0] = 0, self.state.n_particles

    def remove_hooks_of(self, owner) -> None:
        """Unregister every hook that is a bound method of ``owner`` (a boundary handle
        taken out of the scene)."""
        for hooks in self.hooks.values():
            hooks[:] = [h for h in hooks if getattr(h, "__self__", None) is not owner]

    # ------------------------------------------------------------------ prepare
    def prepare(self) -> None:
        """Allocate buffers, pack coefficient tables, check the time step, build lists."""
        st = self.state
        n, T = st.n_particles, self.threads
        if not self._bindings and not self._bonds:
            raise ValueError("no contact model: call add_contact_model() first")
        if not hasattr(self, "wall_kind"):
            w = self._walls
            self.wall_kind = np.array(w["kind"], dtype=np.int32)
            self.wall_point = np.array(w["point"], dtype=np.float64).reshape(-1, 3)
            self.wall_axis = np.array(w["axis"], dtype=np.float64).reshape(-1, 3)
            self.wall_radius = np.array(w["radius"], dtype=np.float64)
            self.wall_extent = np.array(w["extent"], dtype=np.float64)
            self.wall_velocity = np.array(w["velocity"], dtype=np.float64).reshape(-1, 3)
            self.wall_radius_rate = np.array(w["radius_rate"], dtype=np.float64)
            self.wall_group = np.array(w["group"], dtype=np.int32)
            self._alloc_wall_buffers()
        self.n_groups = int(max(st.group.max(initial=0),
                                self.wall_group.max(initial=0)) + 1)
        self._build_tables()
        self.history_width = max([1] + [b.model.history_width for b in self._bindings])
        # forces
        self.force_buf = np.zeros((T, n, 3))
        self.torque_buf = np.zeros((T, n, 3))
        self.contact_stats = np.zeros((T, N_CONTACT_STATS))
        self.body_stats = np.zeros((T, ki.N_BODY_STATS))
        self.body_chunks = ki.even_chunks(st.n_bodies, T)
        self.row_chunks = ki.even_chunks(n, T)
        # bonds: exclusion lists (CSR, sorted partners)
        self._build_bond_exclusion()
        self._bind_bond_tables()
        self._setup_broad_phase()
        self._scratch = np.zeros((n, 16), dtype=np.int32)
        self._row_count = np.zeros(n, dtype=np.int64)
        self._row_touch = np.zeros(n, dtype=np.int64)
        cap = max(16, 4 * n)
        H = self.history_width
        self._tab = [self._empty_table(cap, H), self._empty_table(cap, H)]
        self._wtab = [self._empty_wall_table(max(16, n // 4), H),
                      self._empty_wall_table(max(16, n // 4), H)]
        self._cur = 0
        self._wcur = 0
        self.n_pairs = 0
        self.n_wall_pairs = 0
        self._prepared = True
        self.dt = choose_time_step(self)
        self._needs_rebuild = True
        self._rebuild()
        self.monitor.check_energy(self)  # the energy monitor's first reference

    def _setup_broad_phase(self) -> None:
        """Radius levels; for scenes with clumps the bodies' bounding spheres too."""
        st = self.state
        # broad phase: spheres directly; scenes with clumps through the bodies' bounding
        # spheres first (see kernels.neighbors.fill_rows_from_bodies)
        counts = np.diff(st.body_start)
        self._body_path = bool(np.any(counts > 1))
        if self._body_path:
            reach = np.linalg.norm(st.offset, axis=1) + st.radius
            self.body_reach = np.maximum.reduceat(reach, st.body_start[:-1].astype(np.int64))
            self.body_level, self.body_level_rmax = kn.assign_levels(self.body_reach)
            nb = st.n_bodies
            self._body_scratch = np.zeros((nb, 16), dtype=np.int32)
            self._body_row_count = np.zeros(nb, dtype=np.int64)
            self._body_row_touch = np.zeros(nb, dtype=np.int64)
            self._body_ids = np.arange(nb, dtype=np.int32)
            self._no_bonds = np.zeros(nb + 1, dtype=np.int64)
        self.level, self.level_rmax = kn.assign_levels(st.radius)

    def _alloc_wall_buffers(self):
        nw, T = self.wall_kind.shape[0], self.threads
        self.wall_force = np.zeros((nw, 3))
        self.wall_stiffness = np.zeros(nw)  # sum of contact normal stiffness [N/m]
        self.wall_normal_force = np.zeros(nw)  # sum of contact normal forces [N]
        self.wall_displacement = np.zeros(nw)
        # per-thread rows padded past a cache line: the wall kernels add to them in their
        # inner loop, and two threads adding to one line (a scene with one wall: 24 bytes
        # per row) made the wall kernel twice as slow on two threads as on one; the rows
        # past nw stay zero (finish_step reads the first nw)
        self.wall_force_buf = np.zeros((T, nw + 3, 3))
        self.wall_stiffness_buf = np.zeros((T, nw + 4, 2))

    def _append_wall_arrays(self, v):
        for name, key in (("wall_kind", "kind"), ("wall_radius", "radius"),
                          ("wall_extent", "extent"), ("wall_radius_rate", "radius_rate"),
                          ("wall_group", "group")):
            arr = getattr(self, name)
            setattr(self, name, np.append(arr, np.array([v[key]], dtype=arr.dtype)))
        for name, key in (("wall_point", "point"), ("wall_axis", "axis"),
                          ("wall_velocity", "velocity")):
            setattr(self, name, np.vstack([getattr(self, name), v[key][None, :]]))
        self._alloc_wall_buffers()
        self.n_groups = max(self.n_groups, int(v["group"]) + 1)
        self._build_tables()
        self._needs_rebuild = True
        self._make_views()

    def rebuild_coefficient_tables(self) -> None:
        """Repack every contact model's coefficient table from its assignments (after
        they were edited)."""
        self._build_tables()

    def _build_tables(self) -> None:
        G = int(max(self.state.group.max(initial=0),
                    self.wall_group.max(initial=0) if hasattr(self, "wall_group") else 0) + 1)
        self.n_groups = G
        self.model_of = np.full((G, G), -1, dtype=np.int32)
        for b in self._bindings:
            b.table = np.zeros((G, G, b.model.n_coefficients))
            for between, row, _ in b.pairs:
                pairs = [(g1, g2) for g1 in range(G) for g2 in range(G)] if between is None \
                    else [tuple(x) for x in between]
                for g1, g2 in pairs:
                    if not (0 <= g1 < G and 0 <= g2 < G):
                        continue
                    b.table[g1, g2] = row
                    b.table[g2, g1] = row
                    self.model_of[g1, g2] = b.model_id
                    self.model_of[g2, g1] = b.model_id

    def _build_bond_exclusion(self):
        n = self.state.n_particles
        if self._bonds:
            allp = np.concatenate([b.pairs for b in self._bonds])
            both = np.concatenate([allp, allp[:, ::-1]])
            order = np.lexsort((both[:, 1], both[:, 0]))
            both = both[order]
            counts = np.bincount(both[:, 0], minlength=n)
            self.bond_start = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(counts, out=self.bond_start[1:])
            self.bond_partner = np.ascontiguousarray(both[:, 1], dtype=np.int32)
        else:
            self.bond_start = np.zeros(n + 1, dtype=np.int64)
            self.bond_partner = np.zeros(1, dtype=np.int32)

    @staticmethod
    def _empty_table(cap, H):
        return dict(row_start=np.zeros(1, dtype=np.int64),
                    pair_i=np.zeros(cap, dtype=np.int32), pair_j=np.zeros(cap, dtype=np.int32),
                    hist=np.zeros((cap, H)))

    @staticmethod
    def _empty_wall_table(cap, H):
        return dict(wall=np.zeros(cap, dtype=np.int32), particle=np.zeros(cap, dtype=np.int32),
                    hist=np.zeros((cap, H)), count=0)

    # ------------------------------------------------------------------ time step
    def critical_time_step(self) -> float:
        """Critical time step [s] of the stiffest single contact the scene can form (see
        :func:`dem_core.timestep.critical_time_step`)."""
        return critical_time_step(self)

    # ------------------------------------------------------------------ neighbours
    def _rebuild(self) -> None:
        st = self.state
        n = st.n_particles
        if self._body_path:
            self._fill_rows_bodies()
        else:
            L = self.level_rmax.shape[0]
            level_cell = 2.0 * self.level_rmax + self.skin
            bucket_start, bucket_item, table_offset, grid = kn.build_hash(
                st.position, self.level, level_cell, L, self.row_chunks)
            while True:
                longest = kn.fill_rows(st.position, st.radius, self.level, st.body, level_cell,
                                       table_offset, grid, bucket_start, bucket_item,
                                       self.bond_start, self.bond_partner, self.skin,
                                       self.row_chunks, self._scratch, self._row_count,
                                       self._row_touch)
                if longest <= self._scratch.shape[1]:
                    break
                self._scratch = np.zeros((n, int(longest * 1.25) + 4), dtype=np.int32)
        old = self._tab[self._cur]
        new = self._tab[1 - self._cur]
        total = int(self._row_count.sum())
        if total > new["pair_i"].shape[0]:
            cap = int(total * 1.3) + 16
            H = self.history_width
            new = self._tab[1 - self._cur] = self._empty_table(cap, H)
        if new["row_start"].shape[0] != n + 1:
            new["row_start"] = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(self._row_count, out=new["row_start"][1:])
        old_rs = old["row_start"] if old["row_start"].shape[0] == n + 1 else np.zeros(n + 1, dtype=np.int64)
        kn.compact_and_merge(self._scratch, self._row_count, new["row_start"], new["pair_i"],
                             new["pair_j"], new["hist"], old_rs, old["pair_j"], old["hist"],
                             self.row_chunks)
        self._cur = 1 - self._cur
        self.n_pairs = total
        self.pair_chunks = self._split_rows(new["row_start"])
        # walls
        wold = self._wtab[self._wcur]
        wnew = self._wtab[1 - self._wcur]
        counts = np.zeros(self.threads, dtype=np.int64)
        kn.count_wall_candidates(st.position, st.radius, self.wall_kind, self.wall_point,
                                 self.wall_axis, self.wall_radius, self.wall_extent, self.skin,
                                 self.row_chunks, counts)
        offsets = np.zeros(self.threads + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        cnt = int(offsets[-1])
        if cnt > wnew["wall"].shape[0]:
            wnew = self._wtab[1 - self._wcur] = self._empty_wall_table(int(cnt * 1.3) + 16,
                                                                       self.history_width)
        kn.fill_wall_list(st.position, st.radius, self.wall_kind, self.wall_point, self.wall_axis,
                          self.wall_radius, self.wall_extent, self.skin, self.row_chunks, offsets,
                          wnew["wall"], wnew["particle"], wnew["hist"], wold["wall"],
                          wold["particle"], wold["count"], wold["hist"])
        wnew["count"] = cnt
        self._wcur = 1 - self._wcur
        self.n_wall_pairs = cnt
        # wall pairs are sorted by particle: an even split by count gives each thread one
        # index range of particles and its share of the work (the wall kernel is a parallel
        # loop of its own; cutting where the pair rows are cut left every wall pair to one
        # thread in a scene without particle pairs, e.g. a membrane on a rigid core)
        if self.threads == 1:
            self.wall_pair_chunks = offsets
        else:
            self.wall_pair_chunks = ki.even_chunks(cnt, self.threads)
        st.reference_position[:] = st.position
        self.wall_displacement[:] = 0.0
        self._needs_rebuild = False
        self.n_rebuilds += 1
        self._buffer_ranges()
        self._make_views()

    def _fill_rows_bodies(self) -> None:
        """Candidate rows of a scene with clumps: body pairs by their bounding spheres,
        then pebble pairs between the near sides of each body pair."""
        st = self.state
        nb = st.n_bodies
        L = self.body_level_rmax.shape[0]
        level_cell = 2.0 * self.body_level_rmax + self.skin
        chunks = self.body_chunks
        bucket_start, bucket_item, table_offset, grid = kn.build_hash(
            st.body_position, self.body_level, level_cell, L, chunks)
        while True:
            longest = kn.fill_rows(st.body_position, self.body_reach, self.body_level,
                                   self._body_ids, level_cell, table_offset, grid, bucket_start,
                                   bucket_item, self._no_bonds, self._body_ids, self.skin,
                                   chunks, self._body_scratch, self._body_row_count,
                                   self._body_row_touch)
            if longest <= self._body_scratch.shape[1]:
                break
            self._body_scratch = np.zeros((nb, int(longest * 1.25) + 4), dtype=np.int32)
        while True:
            longest = kn.fill_rows_from_bodies(
                self._body_scratch, self._body_row_count, st.body_start, st.position, st.radius,
                st.body_position, self.body_reach, self.bond_start, self.bond_partner,
                self.skin, self._scratch, self._row_count, self._row_touch)
            if longest <= self._scratch.shape[1]:
                break
            self._scratch = np.zeros((st.n_particles, int(longest * 1.25) + 4), dtype=np.int32)

    #: cost of an overlapping pair (contact law) relative to a pair only tested for
    #: distance, for splitting the pair table among threads (measured on P1: ~40 vs ~3 ns)
    CONTACT_WORK = 12

    def _split_rows(self, row_start: np.ndarray) -> np.ndarray:
        """Thread chunks of the pair table, cut at row boundaries where the work (pairs
        plus ``CONTACT_WORK`` per overlapping pair) is even.  A packed bed next to a
        falling cloud has the same pair count per particle but far more contacts."""
        T = self.threads
        total = int(row_start[-1])
        if T == 1:
            return np.array([0, total], dtype=np.int64)
        work = np.cumsum(self._row_count + self.CONTACT_WORK * self._row_touch)
        cut_rows = np.searchsorted(work, work[-1] * np.arange(1, T) / T, side="right")
        return np.concatenate([[0], row_start[cut_rows], [total]]).astype(np.int64)

    def _buffer_ranges(self) -> None:
        """Index range of particles each thread's force buffer can receive: the union over
        the pair, wall-pair and bond lists of what its chunk holds.  Hooks write into
        buffer 0, which then covers every particle."""
        n, T = self.state.n_particles, self.threads
        lo = np.full(T, n, dtype=np.int64)
        hi = np.zeros(T, dtype=np.int64)
        tab = self._tab[self._cur]
        wt = self._wtab[self._wcur]
        lists = [(self.pair_chunks, (tab["pair_i"], tab["pair_j"])),
                 (self.wall_pair_chunks, (wt["particle"],))]
        lists += [(b.chunks, (b.pairs[:, 0], b.pairs[:, 1])) for b in self._bonds]
        for chunks, arrays in lists:
            for t in range(T):
                a, c = chunks[t], chunks[t + 1]
                if c > a:
                    for arr in arrays:
                        seg = arr[a:c]
                        lo[t] = min(lo[t], int(seg.min()))
                        hi[t] = max(hi[t], int(seg.max()) + 1)
        if self.hooks["pre_force"] or self.hooks["post_force"]:
            lo[0], hi[0] = 0, n
        self.buf_lo, self.buf_hi = lo, hi

    def _make_views(self):
        st = self.state
        tab = self._tab[self._cur]
        wt = self._wtab[self._wcur]
        self._pair_view = PairView(tab["pair_i"], tab["pair_j"], tab["hist"], self.pair_chunks)
        self._wall_pair_view = WallPairView(wt["wall"], wt["particle"], wt["hist"], self.wall_pair_chunks)
        self._particle_view = ParticleView(st.position, st.velocity, st.angular_velocity,
                                           st.radius, st.group, st.inv_mass)
        self._wall_view = WallView(self.wall_kind, self.wall_point, self.wall_axis, self.wall_radius,
                                   self.wall_extent, self.wall_velocity, self.wall_radius_rate,
                                   self.wall_group)
        self._out = ForceOutput(self.force_buf, self.torque_buf, self.wall_force_buf,
                                self.wall_stiffness_buf, self.contact_stats)

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` time steps (see the class docstring for the order)."""
        if not self._prepared:
            self.prepare()
        st = self.state
        dt = self.dt
        half_skin = 0.5 * self.skin
        summary = self.summary
        hooks_pre, hooks_post, hooks_int = (self.hooks[h] for h in HOOKS)
        has_walls = self.wall_kind.shape[0] > 0
        monitor = self.monitor
        for _ in range(n):
            if self._needs_rebuild:
                self._rebuild()
            for h in hooks_pre:
                h(self)
            pv = self._particle_view
            out = self._out
            for b in self._bindings:
                if self.n_pairs:
                    b.model.pair_kernel(self._pair_view, pv, b.table, self.model_of, b.model_id, dt, out)
                if has_walls and self.n_wall_pairs and b.model.wall_kernel is not None:
                    b.model.wall_kernel(self._wall_pair_view, pv, self._wall_view, b.table,
                                        self.model_of, b.model_id, dt, out)
            for b in self._bonds:
                b.model.pair_kernel(b.view, pv, b.table, b.model_of, 0, dt, out)
            for h in hooks_post:
                h(self)
            if st.spheres_only:
                ki.integrate_spheres(
                    dt, self.gravity, self.local_damping, self.body_chunks, st.position,
                    st.velocity, st.body_angular_momentum, st.angular_velocity,
                    st.body_orientation, st.body_mass, st.body_inertia, st.fixed_dof,
                    st.prescribed_velocity, st.prescribed_angular_velocity, st.attached_wall,
                    self.wall_velocity, st.body_force, st.body_torque, st.radius,
                    st.reference_position, self.force_buf, self.torque_buf, self.buf_lo,
                    self.buf_hi, self.body_stats, self.record_body_forces)
            else:
                ki.integrate_bodies(
                    dt, self.gravity, self.local_damping, self.body_chunks,
                    st.body_start, st.body_position, st.body_velocity, st.body_angular_momentum,
                    st.body_angular_velocity, st.body_orientation, st.body_mass, st.body_inertia,
                    st.fixed_dof, st.prescribed_velocity, st.prescribed_angular_velocity,
                    st.attached_wall, self.wall_velocity, st.body_force, st.body_torque,
                    st.offset, st.radius, st.position, st.velocity, st.angular_velocity,
                    st.reference_position, self.force_buf, self.torque_buf, self.buf_lo,
                    self.buf_hi, self.body_stats, self.record_body_forces)
            ki.finish_step(dt, self.body_stats, self.contact_stats, self.wall_force_buf,
                           self.wall_stiffness_buf, self.wall_force, self.wall_stiffness,
                           self.wall_normal_force, self.wall_point, self.wall_velocity, self.wall_radius,
                           self.wall_radius_rate, self.wall_displacement, summary)
            self.step_count += 1
            self.time += dt
            monitor.check_step(self)
            d = math.sqrt(summary[ki.S_MAX_DISP2])
            if d > half_skin or d + summary[ki.S_WALL_DISP] > self.skin:
                self._needs_rebuild = True
            if self.step_count % ENERGY_CHECK_EVERY == 0:
                monitor.check_energy(self)
            for h in hooks_int:
                h(self)
        monitor.check_energy(self)

    def run(self, steps: int, until: Callable[[Simulation], bool] | None = None,
            check_every: int = 100) -> int:
        """Run up to ``steps`` steps; stop early when ``until(sim)`` is true (checked every
        ``check_every`` steps).  Returns the number of steps done."""
        done = 0
        while done < steps:
            k = min(check_every, steps - done)
            self.step(k)
            done += k
            if until is not None and until(self):
                break
        return done

    # ------------------------------------------------------------------ measures
    @property
    def unbalanced_force_ratio(self) -> float:
        """Mean |net force| on free bodies over mean |contact force| (last step) [-]."""
        s = self.summary
        if s[ki.S_N_FREE] == 0 or s[ki.S_ACTIVE] == 0 or s[ki.S_FORCE_SUM] == 0.0:
            return math.inf if s[ki.S_N_FREE] else 0.0
        return (s[ki.S_UNBALANCED_SUM] / s[ki.S_N_FREE]) / (s[ki.S_FORCE_SUM] / s[ki.S_ACTIVE])

    @property
    def n_contacts(self) -> int:
        """Force-carrying contacts in the last step (particle and wall)."""
        return int(self.summary[ki.S_ACTIVE])

    def particle_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pair_i, pair_j, history) of the current pair table (views)."""
        tab = self._tab[self._cur]
        k = self.n_pairs
        return tab["pair_i"][:k], tab["pair_j"][:k], tab["hist"][:k]

    def wall_pairs(self):
        wt = self._wtab[self._wcur]
        k = wt["count"]
        return wt["wall"][:k], wt["particle"][:k], wt["hist"][:k]

    def contact_forces(self) -> dict[str, np.ndarray]:
        """Every force-carrying contact now, with its point, normal and force (see
        :func:`dem_core.measures.contact_forces`)."""
        from dem_core.measures import contact_forces

        return contact_forces(self)

    def memory_bytes(self) -> dict[str, int]:
        """Bytes held by state, contact tables and broad phase."""
        tabs = sum(a.nbytes for t in self._tab for a in t.values() if isinstance(a, np.ndarray))
        wt = sum(a.nbytes for t in self._wtab for a in t.values() if isinstance(a, np.ndarray))
        bp = self._scratch.nbytes + self._row_count.nbytes + self.level.nbytes
        forces = self.force_buf.nbytes + self.torque_buf.nbytes
        return dict(state=self.state.nbytes(), contacts=tabs + wt, broad_phase=bp, forces=forces)
