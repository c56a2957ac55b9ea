"""The simulation: state, walls, contact models, hooks, and the stepping loop."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from dem_core import energy, fused
from dem_core.config import BoundCalls, select_variant, set_threads
from dem_core.contacts import ContactTables
from dem_core.interactions import Interactions
from dem_core.kernels import integrate as ki
from dem_core.kernels.pairs import N_CONTACT_STATS, N_CONTACT_STATS_ENERGY, ForceOutput, ParticleView
from dem_core.measures import SceneMeasures
from dem_core.monitor import ENERGY_CHECK_EVERY, Monitor, NumericalBlowUp  # noqa: F401 - re-exported
from dem_core.state import State
from dem_core.timestep import (  # noqa: F401 - TimeStepTooLarge re-exported
    TimeStepTooLarge,
    choose_time_step,
    critical_time_step,
    recheck_time_step,
)
from dem_core.walls import WallSet, wall_aliases

HOOKS = ("pre_force", "post_force", "post_integrate")


@wall_aliases
class Simulation(SceneMeasures):
    """A DEM scene and its stepping loop.

    Order of one step (:meth:`step`):

    1. neighbour list: rebuilt only when a pebble may have moved by more than half the
       Verlet skin (or a wall by the rest of it) since the last build; contact history
       is carried over by merging the sorted tables;
    2. ``pre_force`` hooks (boundary plugins); a hook that applies forces adds them to
       ``force_buf[0]`` / ``torque_buf[0]``;
    3. contact forces: for each contact model, its pair kernel over the particle pair
       table and its wall kernel over the particle-wall table; then each bond set's kernel
       over its persistent pair list (forces per thread, no races;
       :meth:`dem_core.interactions.Interactions.apply`);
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
    or bodies is a numba kernel over flat arrays.  The simulation keeps the step and
    delegates: the walls to ``walls`` (:class:`dem_core.walls.WallSet`), contact models
    and bond sets to ``interactions`` (:class:`dem_core.interactions.Interactions`), the
    neighbour lists to ``contacts`` (:class:`dem_core.contacts.ContactTables`), the time
    step to :mod:`dem_core.timestep`, the numerical checks to :mod:`dem_core.monitor`, the
    integration of steps 5-6 to :func:`dem_core.kernels.integrate.advance` and what it
    reports (``unbalanced_force_ratio``, ``n_contacts``, ...) to
    :class:`dem_core.measures.SceneMeasures`;
    a checkpoint saves their state (:func:`dem_core.io.checkpoint.simulation_state`).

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
    track_energy: keep the energy account from the first step (:mod:`dem_core.energy`;
        :meth:`account_energy` opens it later).
    fuse_steps: run many steps per kernel call when the scene allows (:mod:`dem_core.fused`).
    """

    def __init__(self, state: State, *, dt: float | None = None, gravity=(0.0, 0.0, 0.0),
                 local_damping: float = 0.0, skin: float | None = None,
                 threads: int | None = None, safety_factor: float = 0.25,
                 force_time_step: bool = False, max_overlap_ratio: float = 0.5,
                 max_step_ratio: float = 0.25, record_body_forces: bool = False,
                 max_energy_gain: float = 0.2, track_energy: bool = False, fuse_steps: bool = False):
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
        self.max_overlap_ratio, self.max_step_ratio = float(max_overlap_ratio), float(max_step_ratio)
        self.sphere_orientation = True  # False: single spheres' orientations stay (unread)
        self.record_body_forces = bool(record_body_forces)
        self.max_energy_gain = float(max_energy_gain)
        self.monitor = Monitor()  # the numerical monitor (dem_core.monitor)
        self.mass_scaling = None  # dem_core.mass_scaling.MassScaling, or None
        self.requested_dt = dt  # None: safety_factor x critical
        self.dt = self.dt_critical = float("nan")
        self.time = 0.0
        self.step_count = 0
        self.hooks: dict[str, list[Callable]] = {h: [] for h in HOOKS}
        self.walls = WallSet(self.threads)  # dem_core.walls
        self.interactions = Interactions(self.threads)  # dem_core.interactions
        self.contacts: ContactTables | None = None  # dem_core.contacts, made by prepare()
        self.prepared = False
        self.needs_rebuild = True
        self.summary = np.zeros(ki.N_SUMMARY)
        self.calls = BoundCalls()  # the step's kernels, bound to their arguments' types
        self.fuse_steps, self.fused_clock = bool(fuse_steps), np.zeros(2)  # dem_core.fused
        self.track_energy = bool(track_energy)
        self.energy_account, self.energy_reference = np.zeros(0), np.zeros(1)  # dem_core.energy
        self.energy_sources: list = []  # handles whose ``work`` [J] the account adds

    # ------------------------------------------------------------------ set-up
    def add_wall(self, kind: str, point, axis, radius: float = 0.0, extent: float = math.inf,
                 group: int = 0, velocity=(0.0, 0.0, 0.0), radius_rate: float = 0.0,
                 outside: bool = False) -> int:
        """Add a rigid wall (see :mod:`dem_core.kernels.walls` for the shapes), also to a
        running scene.  point [m], axis (unit vector, normalised here), radius [m]
        (cylinder), extent [m] (disk radius or cylinder half length), velocity [m/s],
        radius_rate [m/s]; ``outside``: a solid cylinder with the particles outside it
        (stored as radius -R).  Returns the wall index."""
        w = self.walls.add(kind, point, axis, radius, extent, group, velocity, radius_rate, outside)
        if self.prepared:
            self._scene_changed()
        return w

    def remove_wall(self, index: int) -> None:
        """Deactivate a wall (indices of the other walls stay valid)."""
        self.walls.remove(index)
        self.needs_rebuild = True

    @property
    def n_walls(self) -> int:
        return self.walls.n

    def add_contact_model(self, model, params, between=None) -> None:
        """Use contact ``model`` (a registered name or plugin object) for group pairs.

        params: dict or the model's ``Params``; between: list of (g1, g2) pairs, or
        ``None`` for every pair of groups present.  On a running scene (e.g. a new
        friction between stages) the tables are repacked and every contact keeps its
        history.
        """
        model = self.interactions.assign(model, params, between)
        if self.prepared:
            if (need := self.interactions.table_width(self.track_energy)) > self.contacts.history_width:
                raise ValueError(f"contact model {model.name!r} needs {need} history values per contact "
                                 f"but the running scene keeps {self.contacts.history_width}; add it "
                                 "before the first step")
            self.rebuild_coefficient_tables()

    def contact_params(self, g1: int, g2: int):
        """(model, Params) of the contact model between groups g1 and g2 (the latest
        assignment that covers the pair); ``None`` if no model covers it."""
        return self.interactions.params_between(g1, g2)

    def set_contact_params(self, g1: int, g2: int, **changes) -> None:
        """Change parameters of the model between groups g1 and g2, also on a running scene
        (e.g. the friction lowered step by step in a sliding test: ``sim.set_contact_params(0,
        1, friction_coefficient=0.4)``); the new values pass the model's own validation.  A
        friction acts at once; a contact keeps the stiffness and dashpot it was born with."""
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
        self.interactions.add_bond_set(model, params, pairs)
        if self.prepared:
            self._scene_changed(exclusion=True)
            self.recheck_time_step()
        return len(self.interactions.bonds) - 1

    def add_spheres(self, position, radius, density: float, group=0,
                    velocity=None, fixed_dof=0) -> range:
        """Add spheres while the scene runs (:meth:`add_state`); ``group``, ``fixed_dof``:
        one value or one per sphere (spheres born fixed leave the critical step alone)."""
        from dem_core.state import SceneBuilder

        (b := SceneBuilder()).add_spheres(position, radius, density=density, group=group,
                                          velocity=velocity, fixed_dof=fixed_dof)
        return self.add_state(b.build())

    def add_state(self, new: State, keep_bodies: int | None = None) -> range:
        """Append the bodies of ``new`` (a :class:`State`, e.g. ``SceneBuilder().build()``),
        also while the scene runs (the membrane replacing a rigid cylinder, a new layer of
        a sample), after the first ``keep_bodies`` bodies (default: all; fewer drops the
        last ones, e.g. a layer made again).  The kept bodies keep their indices, state,
        contacts and history; contacts with dropped particles go.  Returns the new
        particles' index range."""
        old = self.state
        if keep_bodies is not None and keep_bodies < old.n_bodies:
            old = old.head(keep_bodies)
            if self.prepared:
                self.contacts.shrink(old.n_particles)
        self.state = State.concatenate(old, new)
        if self.prepared:
            st = self.state
            st.reference_position[old.n_particles:] = st.position[old.n_particles:]
            self._allocate_forces()
            self.contacts.grow(st, old.n_particles)
            self._scene_changed(exclusion=True)
            self.recheck_time_step()
        return range(old.n_particles, self.state.n_particles)

    def replace_state(self, state: State) -> None:
        """Take ``state`` (a checkpoint of a scene that grew); empty contact tables."""
        self.state = state
        self._allocate_forces()
        self.contacts = ContactTables(state, self.threads, self.skin,
                                      self.interactions.table_width(self.track_energy))
        self.interactions.build_exclusion(state.n_particles)
        self.refresh_views()

    def account_energy(self) -> None:
        """Open the energy account now, also on a running scene (:mod:`dem_core.energy`)."""
        self.track_energy = True
        if self.prepared:
            self._allocate_forces()
            self.contacts.widen(self.interactions.table_width(True))
            self.refresh_views()
            energy.start(self)

    def add_energy_source(self, handle) -> None:
        """A boundary whose hook applies forces keeps their work in ``handle.work`` [J]."""
        self.energy_sources.append(handle)

    def recheck_time_step(self) -> None:
        """After the scene changed: see :func:`dem_core.timestep.recheck_time_step`."""
        recheck_time_step(self)

    def add_hook(self, when: str, fn: Callable[[Simulation], None]) -> None:
        if when not in HOOKS:
            raise ValueError(f"hook must be one of {HOOKS}, got {when!r}")
        self.hooks[when].append(fn)
        if self.prepared and when in ("pre_force", "post_force"):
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
        if self.interactions.empty:
            raise ValueError("no contact model: call add_contact_model() first")
        self.interactions.build_tables(self.n_groups)
        self.interactions.build_exclusion(st.n_particles)
        self._allocate_forces()
        self.contacts = ContactTables(st, self.threads, self.skin,
                                      self.interactions.table_width(self.track_energy))
        self.prepared = True
        if self.track_energy:
            energy.start(self)
        self.dt = choose_time_step(self)
        self.rebuild_neighbours()
        self.monitor.check_energy(self)  # the energy monitor's first reference

    def _allocate_forces(self) -> None:
        n, T, e = self.state.n_particles, self.threads, self.track_energy
        self.force_buf = np.zeros((T, n, 3))
        self.torque_buf = np.zeros((T, n, 3))
        self.contact_stats = np.zeros((T, N_CONTACT_STATS_ENERGY if e else N_CONTACT_STATS))
        self.body_stats = np.zeros((T, ki.N_BODY_STATS))
        self.body_energy = np.zeros((T if e else 0, ki.N_BODY_ENERGY))  # dem_core.energy
        self.body_chunks = ki.even_chunks(self.state.n_bodies, T)

    def _scene_changed(self, exclusion: bool = False) -> None:
        """Walls, bonds or particles were added to a running scene: repack the tables,
        rebuild the neighbour lists at the next step."""
        self.rebuild_coefficient_tables()
        if exclusion:
            self.interactions.build_exclusion(self.state.n_particles)
        self.needs_rebuild = True
        self.refresh_views()

    @property
    def n_groups(self) -> int:
        """Groups of particles and walls (the size of the coefficient tables)."""
        return int(max(self.state.group.max(initial=0), self.walls.max_group()) + 1)

    @property
    def model_of(self) -> np.ndarray:
        """(G, G) index of the contact model between two groups (-1: none)."""
        return self.interactions.model_of

    def rebuild_coefficient_tables(self) -> None:
        """Repack every contact model's coefficient table from its assignments (after
        they were edited)."""
        self.interactions.build_tables(self.n_groups)

    # ------------------------------------------------------------------ time step
    def critical_time_step(self) -> float:
        """Critical time step [s] of the stiffest single contact the scene can form (see
        :func:`dem_core.timestep.critical_time_step`)."""
        return critical_time_step(self)

    # ------------------------------------------------------------------ neighbours
    def rebuild_neighbours(self) -> None:
        """Build the neighbour lists now (the step does when particles moved far enough)."""
        it = self.interactions
        self.contacts.rebuild(self.state, self.walls, it.bond_start, it.bond_partner)
        self.needs_rebuild = False
        self.buf_lo, self.buf_hi = self.contacts.buffer_ranges(self.state.n_particles, it.bonds)
        if self.hooks["pre_force"] or self.hooks["post_force"]:
            self.buf_lo[0], self.buf_hi[0] = 0, self.state.n_particles  # hooks write buffer 0
        self.refresh_views()

    def refresh_views(self) -> None:
        """Re-make the views the kernels read (after arrays were replaced, e.g. by a
        checkpoint)."""
        st = self.state
        self.pair_view, self.wall_pair_view = self.contacts.views()
        self.particle_view = ParticleView(st.position, st.velocity, st.angular_velocity,
                                           st.radius, st.group, st.inv_mass)
        self.wall_view = self.walls.view()
        w = self.walls
        self.force_output = ForceOutput(self.force_buf, self.torque_buf, w.force_buf, w.stiffness_buf,
                                self.contact_stats)
        self.calls.clear()  # the arguments were re-made

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` time steps (see the class docstring for the order)."""
        select_variant(self.state.n_particles)  # dem_core.config.ONE_THREAD_VARIANT
        if not self.prepared:
            self.prepare()
        if self.fuse_steps and fused.eligible(self):
            return fused.step(self, n)
        dt = self.dt
        half_skin = 0.5 * self.skin
        summary = self.summary
        hooks_pre, hooks_post, hooks_int = (self.hooks[h] for h in HOOKS)
        monitor = self.monitor
        for _ in range(n):
            if self.needs_rebuild:
                self.rebuild_neighbours()
            for h in hooks_pre:
                h(self)
            self.interactions.apply(self, dt)
            for h in hooks_post:
                h(self)
            ki.advance(self, dt)
            self.step_count += 1
            self.time += dt
            monitor.check_step(self)
            d = math.sqrt(summary[ki.S_MAX_DISP2])
            if d > half_skin or d + summary[ki.S_WALL_DISP] > self.skin:
                self.needs_rebuild = True
            if self.step_count % ENERGY_CHECK_EVERY == 0:
                monitor.check_energy(self)
            for h in hooks_int:
                h(self)
        monitor.check_energy(self, trailing=True)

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
