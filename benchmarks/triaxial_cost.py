#!/usr/bin/env python3
"""Cost of the paper-scale triaxial test (``scenarios/triaxial_paper.yaml``): the real
specimen's counts, each phase's cost per step on 1 and 2 threads with its breakdown, and
the projected wall time of one confining pressure, preparation included.

Usage::

    python benchmarks/triaxial_cost.py [--scenario scenarios/triaxial_paper.yaml]
        [--steps 2000] [--threads 1 2] [--specimen FILE.npz] [--set KEY=VALUE ...]

What is timed, per thread count (each phase after 20 untimed steps that compile and warm):

* **preparation**: the whole specimen (below) packed in the rigid cylinder under gravity,
  the compaction plate on it (the last layer's compaction);
* **consolidation** and **shear**: the whole specimen (every layer's clasts, at about the
  design void ratio) inside the membrane at sigma_c, the plates servo-held (consolidation),
  then moving at the shear's speed.

The dense specimen is made once, untimed, as the protocol makes a layer but in one go and
soft: every layer's clasts placed without overlaps at full size in a cylinder
``--loose`` (3.6) times the specimen's height, settled under gravity without friction
at ``--soften`` (0.01) of the clasts' moduli and a time step as much longer (the lid
following the highest clast down), compacted by the lid at 0.5 m/s to the design height
(or until it carries ``--max-stress``, 20 kPa), then stiffened back to the real moduli in
four steps, ``--relax`` steps each, and its velocities zeroed.  The protocol's own
preparation of three layers is what the projection below prices.

Mass scaling (:mod:`dem_core.mass_scaling`) as the scenario's consolidation stage asks
(``stages[1].mass_scaling``: the paper scenario's smaller clasts made heavier for a 4x
step; the preparation, under gravity, keeps the real masses), or ``--mass-scaling GAIN``
for the clasts (1: the real masses); the shear's inertia number (Eq. 19) is printed with
the scaled masses, with the mass added.  ``--set KEY=VALUE`` changes the
scenario as ``demrun --set`` does.  The consolidation is timed after ``--warm`` (2000)
untimed steps: the membrane's first fall onto the specimen (it starts a gap away, and a
rubber particle under the pressure accelerates at 2e4 m/s^2) rebuilds the neighbour lists
every few steps, which the rest of the consolidation does not.

Projection (one pressure), each phase its steps times its measured cost per step:

* shear: ``axial_strain / strain_rate / dt`` steps (exact);
* consolidation: the reduced scenario's measured consolidation time (0.10 s at 50 kPa,
  pressure ramp included) scaled with the specimen height (0.6 / 0.14 m), a time that
  grows with the distance the waves travel;
* preparation: the reduced scenario's measured 1.05 s of simulated time per layer scaled
  with the layer height (0.2 / 0.07 m: the fall and the plate strokes grow with it), at
  the cost per step of the layers present: while layer k is made, k of the layers are
  there, so the mean cost is (layers + 1) / (2 layers) of the whole specimen's (the cost
  per step is proportional to the pebbles).

The neighbour lists: each phase prints how often they were built in its timed steps; the
projection also prints its total without them, a lower bound.

The breakdown: each kernel call of the step loop timed by :mod:`dem_core.profile` (contact
laws, bonds, the membrane's pressure, integration, neighbour lists, the rest); the contact-law time is split
between clast-clast, clast-membrane, membrane-membrane and wall contacts in proportion to
their numbers (one kernel per law, the same work per pair).

Prints element-steps/s (particles + contacts + bonds per second of wall time) per phase
and thread count, and ends with ``projected_hours_2_threads=<float>``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: measured on scenarios/triaxial.yaml (50 kPa, 2026-12-22): simulated time per layer of
#: 70 mm [s] and of the consolidation of the 140 mm specimen [s]
REDUCED_PREP_TIME_PER_LAYER, REDUCED_LAYER = 1.05, 0.07
REDUCED_CONSOLIDATION_TIME, REDUCED_HEIGHT = 0.10, 0.14


#: scenario overrides (``--set KEY=VALUE``) of every scene built
OVERRIDES: list[str] = []


def _build(path: Path, threads: int, pressure: float):
    from dem_core.scenario import check_file
    from dem_core.scenario.run import build

    sc, params = check_file(path, ["sweep=null", f"threads={threads}",
                                   f"protocol.params.confining_pressure={pressure!r}",
                                   *OVERRIDES])
    return build(sc, params, str(path))


def _counts(params) -> dict:
    """Clasts and pebbles of every layer as the protocol draws them (its seeds)."""
    from dem_plugins.protocol.triaxial import _sizes

    pr = params.preparation
    vs = math.pi * pr.radius**2 * (pr.height / pr.layers) / (1 + pr.void_ratio)
    out = {"sizes": [], "choice": []}
    for layer in range(pr.layers):
        s, c = _sizes(params, vs, pr.seed + 7919 * layer, params._templates)
        out["sizes"].append(s)
        out["choice"].append(c)
    sizes, choice = np.concatenate(out["sizes"]), np.concatenate(out["choice"])
    n_peb = np.array([len(t.radius) for t in params._templates])[choice]
    return {"sizes": sizes, "choice": choice, "clasts": len(sizes), "pebbles": int(n_peb.sum()),
            "solid_volume": vs * pr.layers}


def _load_specimen(file: Path, key: str):
    """(State, top) kept by :func:`dense_specimen` in ``file``, or None."""
    from dem_core.state import State

    if not file.is_file():
        return None
    with np.load(file) as z:
        if str(z["_key"]) != key:
            return None
        return State.from_fields({k: z[k] for k in z.files}), float(z["_top"])


def dense_specimen(path: Path, args):
    """The whole specimen near its design void ratio (module doc): returns its State and
    the top of the specimen [m]; kept in ``--specimen`` (an .npz) for the next run with
    the same scenario and settings."""
    key = f"{path}|settle|{args.loose}|{args.relax}|{args.soften}|{args.max_stress}"
    if args.specimen is not None and (got := _load_specimen(args.specimen, key)) is not None:
        print(f"dense specimen: {got[0].n_bodies} clasts from {args.specimen}")
        return got
    from dem_core.shapes.placement import add_placement, place_clumps
    from dem_core.state import SceneBuilder

    t0 = time.perf_counter()
    run = _build(path, max(args.threads), args.pressure)
    sim, handle = run.sim, run.protocol
    params = handle.params
    pr = params.preparation
    c = _counts(params)
    z0, top = pr.z_bottom, pr.z_bottom + args.loose * pr.height
    pl = place_clumps(params._templates, c["sizes"],
                      dict(shape="cylinder", center=(0.0, 0.0), radius=pr.radius,
                           z_min=z0, z_max=top),
                      seed=pr.seed, attempts=params.clasts.attempts, template_choice=c["choice"])
    if pl.n_placed < c["clasts"]:
        raise SystemExit(f"only {pl.n_placed} of {c['clasts']} clasts found room in "
                         f"{args.loose} x the specimen's height: raise --loose")
    b = SceneBuilder()
    add_placement(b, params._templates, pl, params.clasts.density, int(params.clast_group))
    sim.add_state(b.build(), keep_bodies=0)
    g = int(params.clast_group)
    steel = int(sim.wall_group[0])
    sim.set_contact_params(g, g, friction_coefficient=0.0)
    sim.set_contact_params(g, steel, friction_coefficient=0.0)
    stiff = {pair: float(sim.contact_params(*pair)[1].effective_modulus)
             for pair in ((g, g), (g, steel))}
    dt = sim.dt

    def soften(factor: float) -> None:  # the critical step goes with 1 / sqrt(modulus)
        for pair, e_c in stiff.items():
            sim.set_contact_params(*pair, effective_modulus=e_c * factor)
        sim.dt = dt / math.sqrt(factor)

    soften(args.soften)
    sim.local_damping = 0.7
    lid = handle._h("compaction_plate")
    w = lid.index
    handle._move_wall(sim, handle._w("loading_plate"), top + 1.0)  # out of the way
    gap = 0.05 * float(np.median(sim.state.radius))
    # soft impacts overlap more for an instant; the specimen's own are checked at the end
    limit, sim.max_overlap_ratio = sim.max_overlap_ratio, 2.0
    step_limit, sim.max_step_ratio = sim.max_step_ratio, 1.0  # the small pebbles of a fall
    # the fall (local damping takes alpha of the weight off a falling clast): the lid
    # follows the highest clast down, out of reach
    fall = 1.2 * math.sqrt(2.0 * (top - z0) / ((1.0 - sim.local_damping) * abs(float(sim.gravity[2]))))
    while sim.time < fall:
        handle._move_wall(sim, w, handle._top(sim) + gap)
        sim.step(args.relax)
    # the compaction: the lid down at 0.5 m/s to the design height, or until it carries
    # max_stress
    lid.set_velocity((0.0, 0.0, -0.5))
    area = math.pi * pr.radius**2
    while sim.wall_point[w, 2] > z0 + pr.height:
        sim.step(args.relax // 10 or 1)
        if float(sim.wall_normal_force[w]) / area > args.max_stress:
            break
    lid.fix()
    sim.step(args.relax)
    print(f"  settled and compacted: {time.perf_counter() - t0:.0f} s", flush=True)
    for factor in np.geomspace(args.soften, 1.0, 5)[1:]:
        soften(float(factor))
        sim.step(args.relax)
    from dem_core.monitor import worst_overlap

    worst = worst_overlap(sim)[1]
    sim.max_overlap_ratio, sim.max_step_ratio = limit, step_limit
    st = sim.state
    st.body_velocity[:] = 0.0
    st.body_angular_velocity[:] = 0.0
    st.body_angular_momentum[:] = 0.0
    z_top = float(sim.wall_point[w, 2])
    e = math.pi * pr.radius**2 * (z_top - z0) / c["solid_volume"] - 1.0
    print(f"dense specimen: {st.n_bodies} clasts, {st.n_particles} pebbles, top at {z_top:.4f} m, "
          f"void ratio {e:.3f} (design {pr.void_ratio}), largest overlap {worst:.3g} of a "
          f"pebble radius, lid stress {float(sim.wall_normal_force[w]) / area:.4g} Pa, made "
          f"in {time.perf_counter() - t0:.0f} s ({sim.step_count} steps)")
    out = st.head(st.n_bodies)
    if args.specimen is not None:
        np.savez(args.specimen, _top=z_top, _key=key, **out.fields_dict())
    return out, z_top


def _label(row: str) -> str:
    """dem_core.profile's row -> this report's part (one contact law, one bond law here)."""
    if "apply_pressure" in row:
        return "pressure"
    if row.startswith(("contacts:", "wall contacts:", "bonds:")):
        return row.split(":")[0]
    return "other" if row in ("monitor", "step end (walls, statistics)") else row


def _time(sim, steps: int, warm: int = 20) -> tuple[float, dict]:
    from dem_core.profile import REST, Profile

    sim.step(warm)
    prof = Profile(sim, first_apart=False)  # warmed: the first calls are steady
    t0 = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t0
    prof.close()
    t: dict = defaultdict(float)
    for row, seconds, _ in prof.rows():
        if row != REST:
            t[_label(row)] += seconds
    t["_rebuilds"] = prof.calls["neighbour lists"]
    return wall / steps, dict(t)


def _pair_split(sim, params) -> dict:
    st = sim.state
    i, j, _ = sim.particle_pairs()
    gc, gm = int(params.clast_group), int(params.membrane_group)
    gi, gj = st.group[i], st.group[j]
    return {"clast-clast": int(np.sum((gi == gc) & (gj == gc))),
            "clast-membrane": int(np.sum(((gi == gc) & (gj == gm)) | ((gi == gm) & (gj == gc)))),
            "membrane-membrane": int(np.sum((gi == gm) & (gj == gm)))}


def _report(phase: str, threads: int, ms: float, t: dict, sim, steps: int, split=None) -> float:
    n = sim.state.n_particles
    bonds = sum(len(b.pairs) for b in sim.interactions.bonds)
    contacts = sim.n_contacts
    rate = (n + contacts + bonds) / ms
    parts = dict(t)
    rebuilds = parts.pop("_rebuilds", 0)
    if split and "contacts" in parts:
        total = sum(split.values()) or 1
        c = parts.pop("contacts")
        for k, v in split.items():
            parts[k + " contacts"] = c * v / total
    parts["the rest"] = max(0.0, ms * steps - sum(parts.values()))
    shown = ", ".join(f"{k} {1e3 * v / steps:.2f}" for k, v in
                      sorted(parts.items(), key=lambda kv: -kv[1]))
    print(f"{phase:13s} threads={threads}: {1e3 * ms:7.2f} ms/step, {n} particles, {contacts} "
          f"contacts, {bonds} bonds; element_steps_per_s={rate:.4g}, "
          f"particle_steps_per_s={n / ms:.4g}; neighbour lists built {rebuilds} times in "
          f"{steps} steps; ms/step: {shown}")
    return ms, t.get("neighbour lists", 0.0) / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "triaxial_paper.yaml")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per phase")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--specimen", type=Path, default=None,
                    help="an .npz that keeps the dense specimen for the next run")
    ap.add_argument("--pressure", type=float, default=5.0e4, help="sigma_c [Pa]")
    ap.add_argument("--loose", type=float, default=3.6, help="height of the cylinder the "
                    "clasts are placed in, of the specimen's")
    ap.add_argument("--relax", type=int, default=300, help="steps between the lid's moves "
                    "and after each stiffening")
    ap.add_argument("--soften", type=float, default=0.01, help="clast moduli while they "
                    "settle, of the scenario's")
    ap.add_argument("--max-stress", type=float, default=2.0e4, help="the compaction stops "
                    "when the lid carries this stress [Pa]")
    ap.add_argument("--warm", type=int, default=2000, help="untimed consolidation steps "
                    "before its timed ones (the membrane's first fall onto the specimen)")
    ap.add_argument("--mass-scaling", type=float, default=None, metavar="GAIN",
                    help="selective mass scaling of the clasts from the consolidation on "
                    "(dem_core.mass_scaling: the critical step sought, x the real masses'; "
                    "default: the scenario's consolidation stage's; 1: the real masses)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario override, as demrun's (e.g. mass_scaling="
                    "'{time_step_gain: 3, groups: [clasts]}')")
    args = ap.parse_args(argv)
    path = args.scenario.resolve()
    OVERRIDES[:] = args.set

    dense, top = dense_specimen(path, args)
    cost: dict = {}
    for threads in args.threads:
        run = _build(path, threads, args.pressure)
        sim, h = run.sim, run.protocol
        # clast tips indent the soft rubber (E_cm 2.12 MPa) by about a membrane particle's
        # radius when the pressure comes on (0.94 r measured at 50 kPa): the monitor allows it
        sim.max_overlap_ratio = max(sim.max_overlap_ratio, 2.0)
        p = h.params
        if threads == args.threads[0]:
            c = _counts(p)
            n_p = c["pebbles"] / c["clasts"]
            lat_n = None
            from dem_plugins.boundary.membrane import _lattice

            lat = _lattice(p.membrane_params(p.preparation.z_bottom, p.preparation.height))
            lat_n = lat.n_particles
            print(f"paper-scale specimen ({path.name}): {c['clasts']} clasts, {c['pebbles']} "
                  f"pebbles (N_p = {n_p:.1f}), {p.preparation.layers} layers; membrane "
                  f"{lat_n} particles, {len(lat.bonds)} bonds; diameter "
                  f"{2 * p.preparation.radius:g} m, height {p.preparation.height:g} m")
        h.on_stage(sim, 0, p.prepare_stage)
        # preparation: the whole specimen packed in the rigid cylinder under gravity (the
        # last layer's compaction; the mean layer stack holds (layers + 1) / (2 layers) of it)
        sim.add_state(dense, keep_bodies=0)
        dt_prep = sim.dt
        h._move_wall(sim, h._w("compaction_plate"), top)
        ms, t = _time(sim, args.steps)
        cost[("preparation", threads)] = _report("preparation", threads, ms, t, sim, args.steps)
        # the whole specimen in the membrane (mass scaling from here on: no gravity), as
        # the scenario's consolidation stage asks or as --mass-scaling says
        gain = args.mass_scaling
        stage = next(st for st in run.scenario.stages if st.name == p.consolidate_stage)
        if gain is None and stage.mass_scaling is not None:
            from dem_core.scenario.run import _mass_scaling

            sim.mass_scaling = _mass_scaling(run.scenario, stage.mass_scaling)
        elif gain is not None and gain > 1.0:
            from dem_core.mass_scaling import MassScaling

            sim.mass_scaling = MassScaling(gain, (int(p.clast_group),))
        sim.add_state(dense, keep_bodies=0)
        h._h("compaction_plate").remove(sim)
        h._move_wall(sim, h._w("loading_plate"), top)
        h._set_friction(sim, None)
        sim.gravity[:] = 0.0
        sim.local_damping = run.scenario.local_damping
        h.phase = 5  # DONE: the specimen is made
        h.on_stage(sim, 1, p.consolidate_stage)  # the pressure ramps up (pressure_ramp)
        # timed after the membrane's first fall onto the specimen (--warm steps)
        ms, t = _time(sim, args.steps, args.warm)
        cost[("consolidation", threads)] = _report("consolidation", threads, ms, t, sim,
                                                   args.steps, _pair_split(sim, p))
        h.on_stage(sim, 2, p.shear_stage)
        if threads == args.threads[0]:
            scaled = ""
            if sim.mass_scaling is not None:
                from dem_core.mass_scaling import report

                rep = report(sim)
                scaled = (f"; mass scaling: {rep['bodies']:.0f} clasts heavier, up to "
                          f"{rep['max_factor']:.3g}x, {100 * rep['added_mass_fraction']:.3g} % "
                          f"mass added, critical step {rep['time_step_gain']:.3g}x")
            print(f"shear: inertia number {h.inertia:.3g} at {args.pressure:g} Pa (Eq. 19; "
                  f"{h.inertia * math.sqrt(args.pressure / 1.25e4):.3g} at 12.5 kPa){scaled}")
        ms, t = _time(sim, args.steps)
        cost[("shear", threads)] = _report("shear", threads, ms, t, sim, args.steps,
                                           _pair_split(sim, p))
        dt = sim.dt
    pr = p.preparation
    h_layer = pr.height / pr.layers
    steps = {
        "preparation": pr.layers * REDUCED_PREP_TIME_PER_LAYER * (h_layer / REDUCED_LAYER) / dt_prep,
        "consolidation": REDUCED_CONSOLIDATION_TIME * (pr.height / REDUCED_HEIGHT) / dt,
        "shear": p.axial_strain / p.strain_rate / dt,
    }
    factor = {"preparation": (pr.layers + 1) / (2.0 * pr.layers), "consolidation": 1.0,
              "shear": 1.0}  # the mean share of the clasts present
    print(f"time step: {dt_prep:.4g} s (preparation), {dt:.4g} s (membrane)")
    hours = {}
    for threads in args.threads:
        parts = {k: steps[k] * factor[k] * cost[(k, threads)][0] / 3600.0 for k in steps}
        bound = sum(steps[k] * factor[k] * (cost[(k, threads)][0] - cost[(k, threads)][1])
                    for k in steps) / 3600.0
        hours[threads] = sum(parts.values())
        print(f"projected, {threads} thread(s): " + ", ".join(
            f"{k} {steps[k]:.3g} steps {v:.2f} h" for k, v in parts.items())
            + f"; total {hours[threads]:.2f} h (without the neighbour lists: {bound:.2f} h)")
    two = hours.get(2, hours[max(hours)] * max(hours) / 2)
    print(f"projected_hours_2_threads={two:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
