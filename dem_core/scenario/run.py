"""Build a :class:`~dem_core.Simulation` from a validated scenario and run its stages."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dem_core import registry
from dem_core.contract import BoundaryHandle, SetupContext
from dem_core.errors import InputError
from dem_core.scenario.loader import ScenarioError
from dem_core.scenario.models import (
    ClumpParticles,
    ExplicitParticles,
    FileParticles,
    LatticeParticles,
    RandomBoxParticles,
    RandomCylinderParticles,
    Scenario,
    SingleClump,
)


@dataclass
class Run:
    """What a scenario built: the simulation, boundary handles and stage results."""

    scenario: Scenario
    sim: object
    plugin_params: dict = field(default_factory=dict)
    boundaries: list = field(default_factory=list)
    stages: list = field(default_factory=list)
    protocol: object = None  # the protocol's handle (see dem_core.contract.HANDLE_MEMBERS)
    fork: tuple | None = None  # (checkpoint, first stage) a run started from (a sweep's shared stages)
    warnings: list = field(default_factory=list)  # what a run should print before it starts
    profile: object = None  # a dem_core.profile.Profile while a run is profiled

    def _sources(self):
        return [h for h in (*self.boundaries, self.protocol)
                if h is not None and not getattr(h, "removed", False)]  # a protocol has none

    def series(self) -> dict:
        """Extra time-series columns offered by the boundaries and the protocol."""
        out = {}
        for h in self._sources():
            if hasattr(h, "series"):
                out.update(h.series(self.sim))
        if self.sim.energy_account.shape[0]:
            from dem_core.energy import UNITS

            terms = self.sim.energy()
            out.update({f"energy_{k}": (terms[k], u) for k, u in UNITS.items()})
        return out

    def describe(self) -> dict:
        """What a snapshot stores about the scene besides the simulation: the group names
        and the triangulated surfaces of the boundaries (``boundary_<k>``, k in
        :attr:`boundaries`)."""
        surfaces = {f"boundary_{k}": h.surface_triangles() for k, h in enumerate(self.boundaries)
                    if hasattr(h, "surface_triangles") and not getattr(h, "removed", False)}
        return {"group_names": list(self.scenario.groups), "surfaces": surfaces}

    def results(self) -> dict:
        """The protocol's headline results {name: (value, units)} (empty without one)."""
        if self.protocol is None or not hasattr(self.protocol, "results"):
            return {}
        return dict(self.protocol.results(self.sim))

    def handle_states(self) -> dict:
        """What the boundary and protocol handles keep across a checkpoint."""
        out = {f"boundary.{k}": h.state() for k, h in enumerate(self.boundaries)
               if hasattr(h, "state")}
        if self.protocol is not None and hasattr(self.protocol, "state"):
            out["protocol"] = self.protocol.state()
        return out

    def restore_handle_states(self, states: dict) -> None:
        for key, d in states.items():
            h = self.protocol if key == "protocol" else self.boundaries[int(key.split(".")[1])]
            h.restore(d)


def _particle_arrays(spec, base_dir: Path):
    if isinstance(spec, ExplicitParticles):
        pos = np.asarray(spec.positions, dtype=float)
        rad = np.full(len(pos), spec.radius)
        vel = np.asarray(spec.velocities, float) if spec.velocities else np.tile(spec.velocity, (len(pos), 1))
    elif isinstance(spec, LatticeParticles):
        nx, ny, nz = spec.counts
        idx = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                       -1).reshape(-1, 3)
        idx = idx[np.lexsort((idx[:, 0], idx[:, 1], idx[:, 2]))]  # layer by layer
        pos = np.asarray(spec.origin) + idx * spec.spacing
        if spec.jitter:
            pos += np.random.default_rng(spec.seed).uniform(-spec.jitter, spec.jitter, pos.shape)
        rad = np.full(len(pos), spec.radius)
        vel = np.tile(spec.velocity, (len(pos), 1))
    elif isinstance(spec, FileParticles):
        from dem_core.io.particles import read_particle_file

        table = read_particle_file(base_dir / spec.path, spec.radius)
        pos, rad = table.position, table.radius
        vel = np.tile(spec.velocity, (len(pos), 1))
    elif isinstance(spec, RandomBoxParticles | RandomCylinderParticles):
        from dem_core.kernels.packing import random_fill

        rng = np.random.default_rng(spec.seed)
        radii = np.sort(rng.uniform(spec.radius_min, spec.radius_max, spec.count))[::-1].copy()
        cyl = isinstance(spec, RandomCylinderParticles)
        if cyl:
            c, R = spec.center, spec.cylinder_radius
            lo = np.array([c[0] - R, c[1] - R, spec.z_min])
            hi = np.array([c[0] + R, c[1] + R, spec.z_max])
        else:
            c, R = (0.0, 0.0), 0.0
            lo, hi = np.asarray(spec.box_min, float), np.asarray(spec.box_max, float)
        pos, placed = random_fill(radii, lo, hi, cyl, c[0], c[1], R, spec.seed, spec.attempts)
        if placed < spec.count:
            raise ScenarioError(
                f"particles ({spec.kind}): only {placed} of {spec.count} spheres found room "
                f"({spec.attempts} tries each); a random fill reaches ~30-35 % solid fraction: "
                "lower 'count', enlarge the region, or use several layers")
        rad = radii
        vel = np.tile(spec.velocity, (len(pos), 1))
    else:  # pragma: no cover - the schema admits no other kind
        raise ScenarioError(f"unknown particle kind {spec.kind!r}")
    return pos, rad, vel


def _add_clumps(b, spec: ClumpParticles, k: int, group: int, base_dir: Path, source: str) -> int:
    """Load the templates, draw the sizes, place the clumps; returns the pebbles added."""
    from dem_core.shapes.clump import load_template
    from dem_core.shapes.gradation import Gradation, arema_no3, sample_sizes
    from dem_core.shapes.placement import add_placement, place_clumps

    templates = []
    for m, name in enumerate(spec.templates):
        try:
            templates.append(load_template(base_dir / name))
        except (OSError, ValueError) as exc:
            raise ScenarioError(f"{source}: particles.{k}.templates.{m}: {exc}") from None
    if spec.gradation is not None:
        g = (arema_no3() if spec.gradation == "arema_no3"
             else Gradation(tuple(spec.gradation.sizes), tuple(spec.gradation.passing)))
        sizes = sample_sizes(g, spec.solid_volume, spec.seed)
    else:
        d = spec.size if spec.size is not None else None
        if spec.count is not None:
            n = spec.count
        else:
            d_ref = d if d is not None else float(np.mean([t.equivalent_diameter for t in templates]))
            n = max(1, int(math.ceil(spec.solid_volume / (math.pi * d_ref**3 / 6.0))))
        sizes = np.full(n, d if d is not None else np.nan)
    choice = np.random.default_rng(spec.seed).integers(0, len(templates), len(sizes))
    if spec.size is None and spec.gradation is None:  # each template at its own size
        sizes = np.array([templates[c].equivalent_diameter for c in choice])
        order = np.argsort(-sizes, kind="stable")
        sizes, choice = sizes[order], choice[order]
    c = spec.container
    container = c.model_dump()
    pl = place_clumps(templates, sizes, container, seed=spec.seed, attempts=spec.attempts,
                      template_choice=choice)
    if pl.n_placed < len(sizes):
        vol = float(np.sum(math.pi * sizes[: pl.n_placed] ** 3 / 6.0))
        raise ScenarioError(
            f"{source}: particles.{k} (clumps): only {pl.n_placed} of {len(sizes)} clumps found "
            f"room ({spec.attempts} tries each; {vol:.4g} m^3 of clast placed); a random "
            "placement reaches ~25-35 % solid fraction: lower solid_volume/count, enlarge the "
            "container, or place the sample in layers")
    return add_placement(b, templates, pl, spec.density, group, spec.velocity)


def _add_single_clump(b, spec: SingleClump, k: int, group: int, base_dir: Path, source: str) -> int:
    from dem_core.shapes.clump import load_template, resting_face, rotation_onto

    try:
        t = load_template(base_dir / spec.template)
    except (OSError, ValueError) as exc:
        raise ScenarioError(f"{source}: particles.{k}.template: {exc}") from None
    s = 1.0 if spec.size is None else spec.size / t.equivalent_diameter
    x = np.asarray(spec.position, float)
    if spec.face == "none":
        q = np.asarray(spec.orientation, float)
        q = q / np.abs(q).max()  # scaled first: [1e300, 1e300, 0, 0] is a rotation too
        q /= np.linalg.norm(q)
    else:
        rf = resting_face(t, scale=s)
        down = spec.face == "down"
        q = rotation_onto(rf.normal, (0.0, 0.0, -1.0) if down else (0.0, 0.0, 1.0))
        # the face plane is at height rf.height from the centre of mass
        x = x + np.array([0.0, 0.0, rf.height if down else -rf.height])
    b.add_bodies(x[None], q[None], t.position * s, t.radius * s,
                 mass=spec.density * t.volume * s**3,
                 principal_inertia=spec.density * np.asarray(t.principal_inertia_per_density) * s**5,
                 group=group, velocity=np.asarray(spec.velocity)[None], volume=t.volume * s**3)
    return t.n_pebbles


#: an initial overlap larger than this fraction of the smaller radius is refused
MAX_INITIAL_OVERLAP = 0.01
#: a time step longer than this is a sign of a stiffness in the wrong units [s]
MAX_TIME_STEP = 1.0


def build(sc: Scenario, plugin_params: dict, source: str = "<scenario>") -> Run:
    """Create the simulation a scenario describes.  The checks that need the geometry are
    made here, before any run: particles that overlap each other or a wall, group pairs
    that can meet without a contact model, the time step (also after each stage's contact
    changes); warnings a run should print go to ``Run.warnings``."""
    from dem_core import SceneBuilder, Simulation, TimeStepTooLarge
    from dem_core.config import max_threads

    base_dir = Path(source).parent
    if sc.threads > max_threads():
        raise ScenarioError(f"{source}: threads: {sc.threads} threads asked for, this machine "
                            f"runs at most {max_threads()} (NUMBA_NUM_THREADS)")
    b = SceneBuilder()
    ranges = []
    for k, spec in enumerate(sc.particles):
        first = sum(len(r) for r in ranges)
        try:
            if isinstance(spec, ClumpParticles | SingleClump):
                add = _add_clumps if isinstance(spec, ClumpParticles) else _add_single_clump
                n = add(b, spec, k, sc.groups.index(spec.group), base_dir, source)
                ranges.append(range(first, first + n))
                continue
            pos, rad, vel = _particle_arrays(spec, base_dir)
            ranges.append(range(first, first + len(pos)))
            b.add_spheres(pos, rad, density=spec.density, group=sc.groups.index(spec.group),
                          velocity=vel)
        except ScenarioError:
            raise
        except (InputError, ValueError) as exc:
            raise ScenarioError(f"{source}: particles.{k} ({spec.kind}): {exc}") from None
    if sc.protocol is not None:  # a protocol that makes its own particles (a sample's first layer)
        plugin = registry.load("protocol", sc.protocol.type)
        if hasattr(plugin, "particles"):
            first = sum(len(r) for r in ranges)
            try:
                n = plugin.particles(plugin_params[("protocol",)], b, base_dir)
            except (InputError, ValueError) as exc:
                raise ScenarioError(f"{source}: protocol ({sc.protocol.type}): {exc}") from None
            ranges.append(range(first, first + n))
    # boundaries made of particles (the membrane) add them before the scene is built
    boundary_particles = {}
    for k, spec in enumerate(sc.boundaries):
        plugin = registry.load("boundary", spec.type)
        if hasattr(plugin, "particles"):
            try:
                blk = plugin.particles(plugin_params[("boundaries", k)])
                first = sum(len(r) for r in ranges)
                n = len(blk["position"])
                b.add_spheres(blk["position"], blk["radius"], density=blk["density"],
                              group=blk["group"])
            except ValueError as exc:
                raise ScenarioError(f"{source}: boundaries.{k} ({spec.type}): {exc}") from None
            boundary_particles[k] = range(first, first + n)
            ranges.append(boundary_particles[k])
    if not ranges:
        raise ScenarioError(f"{source}: particles: the scene has no particles; give a "
                            "'particles' entry or a boundary made of particles (membrane, "
                            "membrane_strip)")
    try:
        sim = Simulation(b.build(), dt=None if sc.time_step == "auto" else float(sc.time_step),
                         gravity=sc.gravity, local_damping=sc.local_damping, threads=sc.threads,
                         skin=sc.skin, safety_factor=sc.safety_factor,
                         max_overlap_ratio=sc.max_overlap_ratio,
                         force_time_step=sc.force_time_step, track_energy=sc.outputs.energy,
                         fuse_steps=sc.fuse_steps)
    except ValueError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    sim.sphere_orientation = sc.outputs.sphere_orientations
    if sc.mass_scaling is not None:
        sim.mass_scaling = _mass_scaling(sc, sc.mass_scaling)
    run = Run(sc, sim, plugin_params)
    for k, spec in enumerate(sc.boundaries):
        plugin = registry.load("boundary", spec.type)
        context = SetupContext(boundary_particles.get(k), tuple(run.boundaries))
        try:
            run.boundaries.append(_handle(spec.type, plugin.setup(
                sim, plugin_params[("boundaries", k)], context)))
        except ValueError as exc:
            raise ScenarioError(f"{source}: boundaries.{k} ({spec.type}): {exc}") from None
    for k, spec in enumerate(sc.contacts):
        sim.add_contact_model(spec.type, plugin_params[("contacts", k)], between=_between(sc, spec))
    if sc.outputs.contact_forces:
        for spec in sc.contacts:
            model = registry.load("contact_model", spec.type)
            if getattr(model, "pair_forces", None) is None:
                raise ScenarioError(
                    f"{source}: outputs.contact_forces: contact model {spec.type!r} offers no "
                    "'pair_forces' kernel, so its contact forces cannot be stored; set "
                    "contact_forces: false")
    try:
        sim.prepare()
    except TimeStepTooLarge as exc:
        if "no stiffness" in str(exc):
            raise ScenarioError(f"{source}: contacts: {_why_no_stiffness(run)}") from None
        raise ScenarioError(f"{source}: time_step: {exc}") from None
    except ValueError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    if sc.protocol is not None:  # after prepare: a protocol may need the time step
        plugin = registry.load("protocol", sc.protocol.type)
        try:
            run.protocol = plugin.attach(sim, plugin_params[("protocol",)], run.boundaries)
        except ValueError as exc:
            raise ScenarioError(f"{source}: protocol ({sc.protocol.type}): {exc}") from None
    for k, stage in enumerate(sc.stages):
        steps = stage.steps if stage.steps is not None else stage.time / sim.dt
        if steps > MAX_STAGE_STEPS:
            raise ScenarioError(
                f"{source}: stages.{k}: {stage.time:g} s at dt {sim.dt:.3g} s is {steps:.3g} "
                f"steps, more than {MAX_STAGE_STEPS:.0e}: is a radius or a stiffness in the "
                "wrong units?")
    _check_contact_coverage(run, source)
    _check_initial_overlaps(run, ranges, source)
    _check_stage_time_steps(run, source)
    if sim.dt > MAX_TIME_STEP:
        where = "contacts.0.params" if len(sc.contacts) == 1 else "contacts.*.params"
        raise ScenarioError(
            f"{source}: {where}: the time step comes out at {sim.dt:.3g} s (critical "
            f"{sim.dt_critical:.3g} s), more than {MAX_TIME_STEP:g} s: the contact stiffnesses are "
            "far too soft for these masses (check the contacts' params and their units, N/m "
            "or Pa)")
    if sim.dt > sim.dt_critical:
        run.warnings.append(
            f"time_step {sim.dt:.4g} s is {sim.dt / sim.dt_critical:.3g} x the critical time "
            f"step {sim.dt_critical:.4g} s (force_time_step: true): the run is expected to be "
            "unstable; the monitor stops it when its energy grows without work done on it")
    return run


def _why_no_stiffness(run: Run) -> str:
    """Why a scene has no stiffness to take its time step from, in the scenario's terms."""
    sc, sim = run.scenario, run.sim
    st = sim.state
    if not np.any(st.inv_mass > 0.0):
        return ("every particle is held in place (clamped or fixed): nothing can move; free "
                "some (e.g. fewer clamp_rows)")
    r = float(st.radius.max())
    for k, spec in enumerate(sc.contacts):
        model = registry.load("contact_model", spec.type)
        kn = model.stiffness(np.asarray(model.pack(run.plugin_params[("contacts", k)]), float), r, r)[0]
        if not kn > 0.0:
            return (f"contacts.{k}.params give the normal stiffness {kn:g} N/m: a contact "
                    "stiffness must be > 0")
    return ("no contact model or bond between the groups present has a stiffness > 0: check "
            "the contacts' params (and their groups)")


#: the most steps a stage may need (at 1e7 steps/s, a day)
MAX_STAGE_STEPS = 1e12


def _spec_of(ranges, particle: int) -> int:
    return next(k for k, r in enumerate(ranges) if particle in r)


def _particle_name(run: Run, ranges, particle: int, source: str) -> str:
    """``particles.K`` of a particle, with the file and line for a particle file."""
    k = _spec_of(ranges, particle)
    name = f"particles.{k}"
    if k < len(run.scenario.particles) and isinstance(run.scenario.particles[k], FileParticles):
        from dem_core.io.particles import read_particle_file

        spec = run.scenario.particles[k]
        f = Path(source).parent / spec.path
        line = read_particle_file(f, spec.radius).line[particle - ranges[k].start]
        name += f" ({f}:{line})"
    return name


def _check_contact_coverage(run: Run, source: str) -> None:
    """Refuse group pairs that can meet without a contact model (they would pass through
    each other without a word), unless the scenario lists them in ``allow_no_contact``."""
    import numpy as np

    sc, sim = run.scenario, run.sim
    allowed = {frozenset((sc.groups.index(a), sc.groups.index(c))) for a, c in sc.allow_no_contact}
    st = sim.state
    present = sorted(set(np.unique(st.group).tolist()))
    wall_groups = set(sim.wall_group[sim.wall_kind >= 0].tolist())
    # walls that stages will add (their 'group' parameter)
    for k, stage in enumerate(sc.stages):
        for m in range(len(stage.add_boundaries)):
            g = getattr(run.plugin_params[("stages", k, "add_boundaries", m)], "group", None)
            if isinstance(g, int):
                wall_groups.add(g)
    model_of = sim.model_of
    G = model_of.shape[0]
    walls_ok = {b.model_id for b in sim.interactions.bindings if b.model.wall_kernel is not None}

    def model(a, c):
        return int(model_of[a, c]) if a < G and c < G else -1

    moves = {g: bool(np.any(st.inv_mass[st.group == g] > 0.0)) for g in present}
    missing = []
    for a in present:
        for c in present:
            if c < a or not (moves[a] or moves[c]):
                continue  # both held in place (a fixed sheet): they never come to meet
            if a == c and len(np.unique(st.body[st.group == a])) < 2:
                continue  # one body: its pebbles never meet each other
            if model(a, c) < 0 and frozenset((a, c)) not in allowed:
                missing.append((a, c, "particles"))
        if not moves[a]:
            continue
        for w in sorted(wall_groups):
            if frozenset((a, w)) in allowed:
                continue
            if model(a, w) < 0:
                missing.append((a, w, "a wall"))
            elif model(a, w) not in walls_ok:
                missing.append((a, w, f"a wall: {sim.interactions.bindings[model(a, w)].model.name} has no "
                                      "wall kernel"))
    if missing:
        pairs = ", ".join(f"[{sc.groups[a]}, {sc.groups[c]}] ({what})" for a, c, what in missing)
        raise ScenarioError(
            f"{source}: contacts: no contact model acts between the groups {pairs}: their "
            "particles would pass through each other (or through the wall) without a word; "
            "add a 'contacts' entry for them, or list the pairs under allow_no_contact if they "
            "are meant to pass through")


def _check_initial_overlaps(run: Run, ranges, source: str) -> None:
    """Refuse particles that overlap each other or a wall by more than
    MAX_INITIAL_OVERLAP of their radius at the start (they would be launched)."""
    import numpy as np

    from dem_core.kernels.walls import pair_gaps

    sim = run.sim
    st = sim.state
    i, j, _ = sim.particle_pairs()
    if len(i):
        d = np.linalg.norm(st.position[j] - st.position[i], axis=1)
        ov = st.radius[i] + st.radius[j] - d
        bad = np.flatnonzero(ov > MAX_INITIAL_OVERLAP * np.minimum(st.radius[i], st.radius[j]))
        bad = bad[sim.model_of[st.group[i[bad]], st.group[j[bad]]] >= 0]
        if len(bad):
            p, q = int(i[bad[0]]), int(j[bad[0]])
            names = [_particle_name(run, ranges, x, source) for x in (p, q)]
            raise ScenarioError(
                f"{source}: {names[0]} / {names[1]}: {len(bad)} pair(s) of "
                f"spheres overlap at the start, e.g. spheres {p} and {q} by "
                f"{ov[bad[0]]:.3g} m; move them apart (a generated packing needs a larger "
                "spacing or a smaller radius)")
    ww, wp, _ = sim.wall_pairs()
    if len(wp):
        gaps = pair_gaps(ww, wp, len(wp), sim.wall_kind, sim.wall_point, sim.wall_axis,
                         sim.wall_radius, sim.wall_extent, st.position, st.radius)
        ratio = -gaps / st.radius[wp]
        free = (st.inv_mass[wp] > 0.0) & (sim.model_of[st.group[wp], sim.wall_group[ww]] >= 0)
        bad = np.flatnonzero((ratio > MAX_INITIAL_OVERLAP) & free)
        if len(bad):
            k = bad[int(np.argmax(ratio[bad]))]
            p, w = int(wp[k]), int(ww[k])
            which = next((n for n, h in enumerate(run.boundaries)
                          if getattr(h, "index", None) == w), None)
            wall = f"boundaries.{which}" if which is not None else f"wall {w}"
            raise ScenarioError(
                f"{source}: {_particle_name(run, ranges, p, source)} / {wall}: {len(bad)} particle(s) "
                f"overlap the wall at the start, e.g. particle {p} by {100 * ratio[k]:.3g} % of "
                f"its radius (at most {100 * MAX_INITIAL_OVERLAP:g} %): it would be launched "
                "off the wall; move the particles or the wall")


def _check_stage_time_steps(run: Run, source: str) -> None:
    """A stage's contact_params may raise a stiffness: with an explicit time step, refuse
    a stage whose new critical time step is below it (an automatic one follows it when
    the stage starts)."""
    sc, sim = run.scenario, run.sim
    if sc.time_step == "auto" or sc.force_time_step:
        return
    for k, stage in enumerate(sc.stages):
        if not stage.contact_params:
            continue
        saved = [(bnd, list(bnd.pairs)) for bnd in sim.interactions.bindings]
        try:
            _assign_stage_contacts(run, k, stage)
            crit = sim.critical_time_step()
        finally:
            for bnd, pairs in saved:
                bnd.pairs[:] = pairs
            sim.rebuild_coefficient_tables()
        if sim.dt > crit:
            raise ScenarioError(
                f"{source}: stages.{k}.contact_params: the stage's contact parameters lower the "
                f"critical time step to {crit:.4g} s, below time_step {sim.dt:.4g} s; give "
                f"time_step <= {sc.safety_factor * crit:.4g} s (or 'auto')")


def _mass_scaling(sc: Scenario, spec):
    """A scenario's (or stage's) mass_scaling entry as :class:`dem_core.mass_scaling.MassScaling`."""
    from dem_core.mass_scaling import MassScaling

    names = spec.groups
    return MassScaling(spec.time_step_gain,
                       None if names is None else tuple(sc.groups.index(n) for n in names))


def _between(sc: Scenario, spec) -> list | None:
    """The group-id pairs of a contacts entry (None: every pair)."""
    return None if spec.between == "all" else [
        (sc.groups.index(a), sc.groups.index(b)) for a, b in spec.between]


def _assign_stage_contacts(run: Run, k: int, stage) -> None:
    """Give the contacts entries that stage ``k`` changes their merged parameters."""
    for n in stage.contact_params:
        c = run.scenario.contacts[n]
        run.sim.add_contact_model(c.type, run.plugin_params[("stages", k, "contact_params", n)],
                                  between=_between(run.scenario, c))


def _apply_stage_changes(run: Run, k: int, stage) -> None:
    """What a stage changes at its start: gravity, contact parameters (contacts and their
    history are kept), boundaries removed and added, the roles of walls (stages[].walls:
    the handle's ``set_role``)."""
    sim = run.sim
    if stage.gravity is not None:
        sim.gravity[:] = stage.gravity
    _assign_stage_contacts(run, k, stage)
    if stage.mass_scaling is not None:
        sim.mass_scaling = _mass_scaling(run.scenario, stage.mass_scaling)
    if stage.contact_params or stage.mass_scaling is not None:
        sim.recheck_time_step()  # another stiffness or mass: an automatic dt follows it
    for n in stage.remove_boundaries:
        run.boundaries[n].remove(sim)
    for m, spec in enumerate(stage.add_boundaries):
        plugin = registry.load("boundary", spec.type)
        handle = _handle(spec.type, plugin.setup(
            sim, run.plugin_params[("stages", k, "add_boundaries", m)],
            SetupContext(None, tuple(run.boundaries))))
        run.boundaries.append(handle)
        if getattr(handle, "index", None) is not None:
            _check_added_wall(sim, int(handle.index), f"stages.{k}.add_boundaries.{m}")
    for n in stage.walls:  # after the additions: a role may name a wall added here
        run.boundaries[n].set_role(sim, run.plugin_params[("stages", k, "walls", n)],
                                   tuple(run.boundaries))


def _handle(name: str, handle):
    """A boundary's handle, checked against the contract (dem_core.contract.BoundaryHandle)."""
    if not isinstance(handle, BoundaryHandle):
        raise registry.PluginError(
            f"boundary plugin {name!r}: its setup returned {type(handle).__name__}, which lacks "
            "'index', 'removed' or 'remove(simulation)' (subclass "
            "dem_core.contract.BoundaryHandleBase)")
    return handle


def _check_added_wall(sim, w: int, key: str) -> None:
    """A wall a stage adds must not cut through the particles where they are now."""
    import numpy as np

    from dem_core.kernels.walls import pair_gaps

    st = sim.state
    n = st.n_particles
    gaps = pair_gaps(np.full(n, w, dtype=np.int32), np.arange(n, dtype=np.int32), n,
                     sim.wall_kind, sim.wall_point, sim.wall_axis, sim.wall_radius,
                     sim.wall_extent, st.position, st.radius)
    g = int(sim.wall_group[w])
    covered = sim.model_of[np.minimum(st.group, sim.model_of.shape[0] - 1), min(g, sim.model_of.shape[0] - 1)] >= 0
    ratio = -gaps / st.radius
    bad = np.flatnonzero((ratio > MAX_INITIAL_OVERLAP) & (st.inv_mass > 0.0) & covered)
    if len(bad):
        p = int(bad[np.argmax(ratio[bad])])
        raise InputError(f"{key}: the wall added at this stage cuts through {len(bad)} "
                         f"particle(s) where they are now (particle {p} by {100 * ratio[p]:.3g} % "
                         "of its radius): place it clear of them")


class StopRequested(Exception):
    """A stop (Ctrl-C, SIGTERM) was requested and honoured between steps; ``stage_index``
    and ``stage_done`` say where the run stands (for the checkpoint)."""

    def __init__(self, what: str, stage_index: int = 0, stage_done: int = 0):
        super().__init__(what)
        self.what, self.stage_index, self.stage_done = what, stage_index, stage_done


#: set by signal handlers; the stage loop checks it between chunks of steps, so a run always
#: stops on a step boundary (never between the force and integration kernels of a step)
STOP: dict = {"requested": None}


def apply_changes_until(run: Run, stage_index: int, first: int = 0) -> None:
    """Re-apply what stages ``first``..``stage_index`` changed, the protocol's
    ``on_stage`` included (for a restart, before restoring)."""
    for k in range(first, stage_index + 1):
        _start_stage(run, k)


def _start_stage(run: Run, k: int) -> None:
    stage = run.scenario.stages[k]
    if run.profile is not None:  # the stage's changes see the scene's own kernels and hooks
        run.profile.close()
    _apply_stage_changes(run, k, stage)
    if run.protocol is not None and hasattr(run.protocol, "on_stage"):
        run.protocol.on_stage(run.sim, k, stage.name)
    if run.profile is not None:
        run.profile.wrap()


def run_stages(run: Run, progress: bool = True, out=sys.stderr, writer=None,
               resume: tuple | None = None, checkpoint=None,
               stop_before: int | None = None) -> list[dict]:
    """Run every stage to its limit; returns one summary dict per stage.  With a
    :class:`~dem_core.io.results.ResultsWriter`, the time series is recorded every
    ``outputs.record_every`` steps and a snapshot written every ``outputs.snapshot_every``
    steps (or the stage's own ``snapshot_every``) and at the end of each stage.  ``resume``: (stage index, steps done in it[,
    True: the stage has not started, apply its changes]); ``stop_before``: end before
    that stage, with a checkpoint that starts it (a sweep's shared stages)."""
    from dem_core.progress import progress_bar

    sim = run.sim
    o = run.scenario.outputs
    results = []
    sc = run.scenario
    first, first_done = resume[:2] if resume else (0, 0)
    started = bool(resume) and not (len(resume) > 2 and resume[2])
    for k_stage, stage in enumerate(sc.stages):
        if k_stage < first:
            continue
        if k_stage == stop_before:
            if checkpoint is not None:
                checkpoint(k_stage, 0)
            break
        if not (started and k_stage == first):
            _start_stage(run, k_stage)
        if stage.steps is not None:
            total = stage.steps
        else:
            total = max(1, int(math.ceil(stage.time / sim.dt)))
        chunk = max(1, min(o.record_every, total // 200 or 1))
        snap = o.snapshot_every if stage.snapshot_every is None else stage.snapshot_every
        criterion = None
        check = 0
        if stage.until_protocol:
            criterion = run.protocol.criterion
            check = int(getattr(run.protocol, "check_every", chunk))
        done = first_done if (started and k_stage == first) else 0
        reason = "steps" if stage.steps is not None else "time"
        t0 = time.perf_counter()
        bar = progress_bar(total, stage.name, "step", progress, out, done)
        while done < total:
            k = min(chunk, total - done)
            if check:  # the criterion runs every check_every steps, whatever the outputs
                k = min(k, check - sim.step_count % check)
            sim.step(k)
            done += k
            bar.update(k)
            if STOP["requested"]:
                bar.close()
                raise StopRequested(STOP["requested"], k_stage, done)
            if writer is not None:
                if sim.step_count % o.record_every < k:
                    writer.record(sim, run.series())
                if snap and sim.step_count % snap < k:
                    writer.snapshot(sim, o.contact_forces)
            if (stage.unbalanced_force_ratio is not None
                    and sim.unbalanced_force_ratio < stage.unbalanced_force_ratio):
                reason = "unbalanced_force_ratio"
                break
            if criterion is not None and sim.step_count % check == 0 and criterion(sim):
                reason = "protocol"
                break
            # after the criterion: what it changed (a servo's correction) is in the
            # checkpoint, and a restart's first call is the next one, as in the run
            if checkpoint is not None and o.checkpoint_every and sim.step_count % o.checkpoint_every < k:
                checkpoint(k_stage, done)
        bar.close()
        wall = time.perf_counter() - t0
        summary = dict(stage=stage.name, steps=done, time=sim.time, stopped_by=reason,
                       wall_s=wall, unbalanced_force_ratio=sim.unbalanced_force_ratio,
                       contacts=sim.n_contacts)
        results.append(summary)
        if writer is not None:
            writer.record(sim, run.series())
            writer.snapshot(sim, o.contact_forces)
            writer.add_stage(summary)
    run.stages = results
    return results
