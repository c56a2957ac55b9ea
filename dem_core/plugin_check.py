"""Every installed plugin run through its contract (:mod:`dem_core.contract`):
``demrun --check-plugins`` and ``tests/test_plugin_contract.py``.

For each plugin of each entry-point group, :func:`check_plugin`

1. loads it (the registry checks the required and optional members);
2. validates the default of every parameter against the parameter's own type and
   bounds (a default that its own field refuses is a bug users meet first);
3. runs a tiny scene:

   * a contact law (``example``: a dict of its parameters): two overlapping spheres must
     be pushed apart, with finite forces; with a wall kernel, a sphere pressed on a
     plane wall must be pushed back, and a law that declares
     ``provides_wall_stiffness`` must report the contact's stiffness to the wall; a bond
     law (``role = "bond"``): two bonded spheres pulled apart must be pulled back;
   * a boundary or a protocol (``example``: a scenario file that uses it, as
     ``"package:relative/path.yaml"`` or a path): the scenario is run for a few steps per
     stage and must complete;
   * an executor: ``map`` over three items, in order.

It returns the problems found (an empty list: the plugin satisfies its contract).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from dem_core import registry

#: steps each stage of an example scenario runs
EXAMPLE_STEPS = 20


def check_all() -> dict[tuple[str, str], list[str]]:
    """{(category, name): problems} of every installed plugin."""
    return {(p.category, p.name): check_plugin(p.category, p.name)
            for p in registry.list_plugins()}


def check_plugin(category: str, name: str) -> list[str]:
    try:
        obj = registry.load(category, name)
    except registry.PluginError as exc:
        return [str(exc)]
    problems = _defaults(obj) if hasattr(obj, "Params") else []
    try:
        if category == "contact_model":
            problems += _contact_scene(obj)
        elif category in ("boundary", "protocol"):
            problems += _example_run(obj)
        elif category == "executor":
            problems += _executor_map(obj)
    except Exception as exc:  # noqa: BLE001 - a plugin's failure is a finding, not a crash
        problems.append(f"its tiny scene raised {type(exc).__name__}: {exc}")
    return [f"{category} {name!r}: {p}" for p in problems]


def _defaults(obj) -> list[str]:
    from pydantic import TypeAdapter, ValidationError
    from pydantic_core import PydanticUndefined

    from dem_core.contract import Member  # noqa: F401 - the contract this module checks

    out = []
    for field, info in obj.Params.model_fields.items():
        if info.default is PydanticUndefined or info.default is None:
            continue
        try:
            from typing import Annotated

            ann = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
            TypeAdapter(ann).validate_python(info.default)
        except ValidationError as exc:
            out.append(f"the default of {field!r} ({info.default!r}) fails its own field: "
                       f"{exc.errors()[0]['msg']}")
    return out


def _example(obj) -> object:
    ex = getattr(obj, "example", None)
    if ex is None:
        raise ValueError("it offers no 'example' (contact laws: a dict of parameters; "
                         "boundaries and protocols: a scenario that uses it), so no scene "
                         "can be run")
    return ex


def _contact_scene(law) -> list[str]:
    from dem_core import SceneBuilder, Simulation

    params = _example(law)
    law.Params.model_validate(params)
    out = []
    r, rho = 0.01, 2500.0
    if getattr(law, "role", "contact") == "bond":
        b = SceneBuilder()
        b.add_spheres([[0.0, 0.0, 0.0], [2 * r, 0.0, 0.0]], r, density=rho,
                      velocity=[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])  # pulled apart
        sim = Simulation(b.build(), dt=None)
        sim.add_bonds(law.name, params, np.array([[0, 1]]))
        closing = []
        for _ in range(50):
            sim.step(1)
            closing.append(sim.state.velocity[1, 0] - sim.state.velocity[0, 0])
        if not np.isfinite(sim.state.position).all():
            return ["two bonded spheres: the positions are not finite"]
        if not min(closing) < 0.0:
            out.append("two bonded spheres pulled apart are not pulled back (the bond gives "
                       "no restoring force)")
        return out
    b = SceneBuilder()
    b.add_spheres([[0.0, 0.0, 0.0], [1.98 * r, 0.0, 0.0]], r, density=rho)
    sim = Simulation(b.build(), dt=None)
    sim.add_contact_model(law.name, params)
    sim.step(20)
    v = sim.state.velocity
    if not (np.isfinite(v).all() and np.isfinite(sim.state.position).all()):
        return ["two overlapping spheres: velocities or positions are not finite"]
    if not v[1, 0] - v[0, 0] > 0.0:
        out.append("two overlapping spheres are not pushed apart (the normal force is not "
                   "repulsive)")
    if law.wall_kernel is None:
        return out
    b = SceneBuilder()
    b.add_spheres([[0.0, 0.0, 0.99 * r]], r, density=rho)
    sim = Simulation(b.build(), dt=None)
    w = sim.add_wall("plane", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    sim.add_contact_model(law.name, params)
    sim.step(1)
    if not sim.state.velocity[0, 2] > 0.0:
        out.append("a sphere pressed on a plane wall is not pushed back (the wall kernel gives "
                   "no repulsive force)")
    if getattr(law, "provides_wall_stiffness", False):
        k = float(sim.wall_stiffness[w])
        if not (k > 0.0 and math.isfinite(k)):
            out.append("it declares provides_wall_stiffness, but a sphere pressed on a wall "
                       f"reports a wall stiffness of {k:g} N/m: its wall kernel must add each "
                       "contact's k_n and normal force to out.wall_stiffness[t, w] (servo walls "
                       "use it for their gain)")
    return out


def _example_path(spec) -> Path:
    text = str(spec)
    if ":" in text and not Path(text).exists():
        from importlib import resources

        package, rel = text.split(":", 1)
        return Path(str(resources.files(package) / rel))
    return Path(text)


def _example_run(plugin) -> list[str]:
    from dem_core.runner import run_scenario
    from dem_core.scenario import check_file

    path = _example_path(_example(plugin))
    sc, _ = check_file(path)
    overrides = ["sweep=null", "outputs.snapshot_every=0", "outputs.checkpoint_every=0",
                 f"outputs.record_every={EXAMPLE_STEPS}"]
    for k in range(len(sc.stages)):
        overrides += [f"stages.{k}.steps={EXAMPLE_STEPS}", f"stages.{k}.time=null",
                      f"stages.{k}.until_protocol=false", f"stages.{k}.unbalanced_force_ratio=null"]
    with tempfile.TemporaryDirectory() as tmp:
        r = run_scenario(path, out=Path(tmp) / "run", overrides=overrides, progress=False,
                         echo=None)
    if not r.ok:
        return [f"its example {path} did not complete {EXAMPLE_STEPS} steps a stage: "
                f"{r.status}: {r.message}"]
    return []


def _executor_map(cls) -> list[str]:
    ex = cls(workers=1)
    try:
        got = ex.map(abs, [-2, 1, -3])
    finally:
        ex.close()
    return [] if list(got) == [2, 1, 3] else [f"map(abs, [-2, 1, -3]) gave {got!r}"]
