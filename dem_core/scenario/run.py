"""Build a :class:`~dem_core.Simulation` from a validated scenario and run its stages."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dem_core import registry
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
    protocol: object = None  # the protocol's handle (see dem_core.registry.PROTOCOL_HANDLE)

    def _sources(self):
        return [h for h in (*self.boundaries, self.protocol)
                if h is not None and not getattr(h, "removed", False)]

    def series(self) -> dict:
        """Extra time-series columns offered by the boundaries and the protocol."""
        out = {}
        for h in self._sources():
            if hasattr(h, "series"):
                out.update(h.series(self.sim))
        return out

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
        table = np.atleast_2d(np.loadtxt(base_dir / spec.path, comments="#"))
        if table.shape[1] == 3:
            if spec.radius is None:
                raise ScenarioError(f"{spec.path}: the file has x y z only; give 'radius' [m]")
            rad = np.full(len(table), spec.radius)
        elif table.shape[1] == 4:
            rad = table[:, 3]
        else:
            raise ScenarioError(f"{spec.path}: expected 3 (x y z) or 4 (x y z r) columns, "
                                f"found {table.shape[1]}")
        pos = table[:, :3]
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
    from dem_core.shapes.placement import place_clumps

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
    n_peb = 0
    for t_idx, s, x, q in zip(pl.template, pl.scale, pl.position, pl.orientation):
        t = templates[t_idx]
        b.add_bodies(x[None], q[None], t.position * s, t.radius * s,
                     mass=spec.density * t.volume * s**3,
                     principal_inertia=spec.density * np.asarray(t.principal_inertia_per_density) * s**5,
                     group=group, velocity=np.asarray(spec.velocity)[None])
        n_peb += t.n_pebbles
    return n_peb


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
                 group=group, velocity=np.asarray(spec.velocity)[None])
    return t.n_pebbles


def build(sc: Scenario, plugin_params: dict, source: str = "<scenario>") -> Run:
    """Create the simulation a scenario describes (checks that need the geometry, such
    as overlapping explicit particles and the time step, are made here, before any run)."""
    from dem_core import SceneBuilder, Simulation, TimeStepTooLarge

    base_dir = Path(source).parent
    b = SceneBuilder()
    ranges = []
    for k, spec in enumerate(sc.particles):
        first = sum(len(r) for r in ranges)
        if isinstance(spec, ClumpParticles | SingleClump):
            add = _add_clumps if isinstance(spec, ClumpParticles) else _add_single_clump
            n = add(b, spec, k, sc.groups.index(spec.group), base_dir, source)
            ranges.append(range(first, first + n))
            continue
        pos, rad, vel = _particle_arrays(spec, base_dir)
        ranges.append(range(first, first + len(pos)))
        b.add_spheres(pos, rad, density=spec.density, group=sc.groups.index(spec.group),
                      velocity=vel)
    # boundaries made of particles (the membrane) add them before the scene is built
    boundary_particles = {}
    for k, spec in enumerate(sc.boundaries):
        plugin = registry.load("boundary", spec.type)
        if hasattr(plugin, "particles"):
            try:
                blk = plugin.particles(plugin_params[("boundaries", k)])
            except ValueError as exc:
                raise ScenarioError(f"{source}: boundaries.{k} ({spec.type}): {exc}") from None
            first = sum(len(r) for r in ranges)
            n = len(blk["position"])
            b.add_spheres(blk["position"], blk["radius"], density=blk["density"],
                          group=blk["group"])
            boundary_particles[k] = range(first, first + n)
            ranges.append(boundary_particles[k])
    if not ranges:
        raise ScenarioError(f"{source}: particles: the scene has no particles; give a "
                            "'particles' entry or a boundary made of particles (membrane, "
                            "membrane_strip)")
    sim = Simulation(b.build(), dt=None if sc.time_step == "auto" else float(sc.time_step),
                     gravity=sc.gravity, local_damping=sc.local_damping, threads=sc.threads,
                     skin=sc.skin, safety_factor=sc.safety_factor,
                     force_time_step=sc.force_time_step)
    run = Run(sc, sim, plugin_params)
    for k, spec in enumerate(sc.boundaries):
        plugin = registry.load("boundary", spec.type)
        extra = {}
        if k in boundary_particles:
            extra = {"particles": boundary_particles[k], "boundaries": run.boundaries}
        try:
            run.boundaries.append(plugin.setup(sim, plugin_params[("boundaries", k)], **extra))
        except ValueError as exc:
            raise ScenarioError(f"{source}: boundaries.{k} ({spec.type}): {exc}") from None
    for k, spec in enumerate(sc.contacts):
        between = None if spec.between == "all" else [
            (sc.groups.index(a), sc.groups.index(c)) for a, c in spec.between]
        sim.add_contact_model(spec.type, plugin_params[("contacts", k)], between=between)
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
        raise ScenarioError(f"{source}: time_step: {exc}") from None
    if sc.protocol is not None:  # after prepare: a protocol may need the time step
        plugin = registry.load("protocol", sc.protocol.type)
        try:
            run.protocol = plugin.attach(sim, plugin_params[("protocol",)], run.boundaries)
        except ValueError as exc:
            raise ScenarioError(f"{source}: protocol ({sc.protocol.type}): {exc}") from None
    # overlapping particles as given (more than 1 % of the smaller radius)
    st = sim.state
    i, j, _ = sim.particle_pairs()
    if len(i):
        d = np.linalg.norm(st.position[j] - st.position[i], axis=1)
        ov = st.radius[i] + st.radius[j] - d
        bad = np.flatnonzero(ov > 0.01 * np.minimum(st.radius[i], st.radius[j]))
        if len(bad):
            p, q = int(i[bad[0]]), int(j[bad[0]])
            spec_of = [next(k for k, r in enumerate(ranges) if x in r) for x in (p, q)]
            raise ScenarioError(
                f"{source}: particles.{spec_of[0]} / particles.{spec_of[1]}: {len(bad)} pair(s) of "
                f"spheres overlap at the start, e.g. spheres {p} and {q} by "
                f"{ov[bad[0]]:.3g} m; move them apart (a generated packing needs a larger "
                "spacing or a smaller radius)")
    return run


def _apply_stage_changes(run: Run, k: int, stage) -> None:
    """What a stage changes at its start: gravity, contact parameters (contacts and their
    history are kept), boundaries removed and added."""
    sim, sc = run.sim, run.scenario
    if stage.gravity is not None:
        sim.gravity[:] = stage.gravity
    for n in stage.contact_params:
        c = sc.contacts[n]
        between = None if c.between == "all" else [
            (sc.groups.index(a), sc.groups.index(b)) for a, b in c.between]
        sim.add_contact_model(c.type, run.plugin_params[("stages", k, "contact_params", n)],
                              between=between)
    for n in stage.remove_boundaries:
        handle = run.boundaries[n]
        for hooks in sim.hooks.values():
            for h in list(hooks):
                if getattr(h, "__self__", None) is handle:
                    hooks.remove(h)
        sim.remove_wall(handle.index)
        handle.removed = True
    import inspect

    for m, spec in enumerate(stage.add_boundaries):
        plugin = registry.load("boundary", spec.type)
        extra = {}
        if "boundaries" in inspect.signature(plugin.setup).parameters:
            extra["boundaries"] = run.boundaries
        run.boundaries.append(plugin.setup(sim, run.plugin_params[("stages", k, "add_boundaries", m)],
                                           **extra))


class StopRequested(Exception):
    """A stop (Ctrl-C, SIGTERM) was requested and honoured between steps; ``stage_index``
    and ``stage_done`` say where the run stands (for the checkpoint)."""

    def __init__(self, what: str, stage_index: int = 0, stage_done: int = 0):
        super().__init__(what)
        self.what, self.stage_index, self.stage_done = what, stage_index, stage_done


#: set by signal handlers; the stage loop checks it between chunks of steps, so a run always
#: stops on a step boundary (never between the force and integration kernels of a step)
STOP: dict = {"requested": None}


def apply_changes_until(run: Run, stage_index: int) -> None:
    """Re-apply what stages 0..stage_index changed (for a restart, before restoring)."""
    for k in range(stage_index + 1):
        _apply_stage_changes(run, k, run.scenario.stages[k])


def run_stages(run: Run, progress: bool = True, out=sys.stderr, writer=None,
               resume: tuple[int, int] | None = None, checkpoint=None) -> list[dict]:
    """Run every stage to its limit; returns one summary dict per stage.  With a
    :class:`~dem_core.io.results.ResultsWriter`, the time series is recorded every
    ``outputs.record_every`` steps and a snapshot written every ``outputs.snapshot_every``
    steps and at the end of each stage."""
    from tqdm import tqdm

    sim = run.sim
    o = run.scenario.outputs
    results = []
    sc = run.scenario
    first, first_done = resume if resume else (0, 0)
    for k_stage, stage in enumerate(sc.stages):
        if k_stage < first:
            continue
        if not (resume and k_stage == first):
            _apply_stage_changes(run, k_stage, stage)
        if stage.steps is not None:
            total = stage.steps
        else:
            total = max(1, int(math.ceil(stage.time / sim.dt)))
        chunk = max(1, min(o.record_every, total // 200 or 1))
        criterion = None
        check = 0
        if stage.until_protocol:
            criterion = run.protocol.criterion
            check = int(getattr(run.protocol, "check_every", chunk))
        done = first_done if (resume and k_stage == first) else 0
        reason = "steps" if stage.steps is not None else "time"
        t0 = time.perf_counter()
        bar = tqdm(total=total, initial=done, desc=stage.name, unit="step", disable=not progress,
                   file=out, dynamic_ncols=True)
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
                if o.snapshot_every and sim.step_count % o.snapshot_every < k:
                    writer.snapshot(sim, o.contact_forces)
            if checkpoint is not None and o.checkpoint_every and sim.step_count % o.checkpoint_every < k:
                checkpoint(k_stage, done)
            if (stage.unbalanced_force_ratio is not None
                    and sim.unbalanced_force_ratio < stage.unbalanced_force_ratio):
                reason = "unbalanced_force_ratio"
                break
            if criterion is not None and sim.step_count % check == 0 and criterion(sim):
                reason = "protocol"
                break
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
