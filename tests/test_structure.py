"""The package's structure: no import cycle between its modules, no module using another
module's private names, a core that imports no plugin, and a command line that parses
and prints while the run API does the work.

Every import counts, those inside functions included: a cycle hidden behind a
function-level import is still a cycle (the modules cannot be understood, tested or
loaded one without the other)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"dem_core": ROOT / "dem_core", "dem_plugins": ROOT / "plugins" / "dem_plugins"}


def _modules() -> dict[str, Path]:
    mods = {}
    for name, base in PACKAGES.items():
        for p in base.rglob("*.py"):
            parts = (name,) + p.relative_to(base).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = p
    return mods


def _imports(mods: dict[str, Path]):
    """(module, imported module, imported name or None) for every import in the package."""
    for mod, path in mods.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                for a in node.names:
                    yield mod, a.name, None
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = mod.split(".")[: None if is_package else -1]
                    parts = parts[: len(parts) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                for a in node.names:
                    yield mod, base, a.name


def _graph():
    mods = _modules()
    edges: dict[str, set[str]] = {m: set() for m in mods}
    private = []
    for mod, base, name in _imports(mods):
        if base.split(".")[0] not in PACKAGES:
            continue
        target = base
        if name and f"{base}.{name}" in mods:
            target = f"{base}.{name}"  # a submodule
        elif name and name.startswith("_") and not name.startswith("__"):
            private.append(f"{mod} imports {name} from {base}")
        if target in mods and target != mod:
            edges[mod].add(target)
    return mods, edges, private


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_the_package_modules():
    mods, edges, _ = _graph()
    assert len(mods) > 40 and sum(map(len, edges.values())) > 80  # the walk saw the package
    assert _cycles(edges) == []


def test_no_module_imports_another_modules_private_names():
    _, _, private = _graph()
    assert private == []


def test_the_core_imports_no_plugin_module():
    """Plugins are found through entry points; the core names none of them."""
    _, edges, _ = _graph()
    core_to_plugins = [f"{m} -> {t}" for m, ts in edges.items() if m.startswith("dem_core")
                       for t in ts if t.startswith("dem_plugins")]
    assert core_to_plugins == []


def test_the_command_line_only_parses_and_prints():
    """``cli.py`` reaches the simulation only through the run API and the subcommands'
    own modules (it imports no kernel, no simulation, no results writer)."""
    _, edges, _ = _graph()
    allowed = {"dem_core", "dem_core.argtypes", "dem_core.errors", "dem_core.registry",
               "dem_core.runner", "dem_core.scenario", "dem_core.scenario.models",
               "dem_core.scenario.sweep", "dem_core.io.checkpoint", "dem_core.io.paths",
               "dem_core.io.results", "dem_core.plugin_check"}
    assert edges["dem_core.cli"] <= allowed, edges["dem_core.cli"] - allowed


def _private_attribute_reads(mods: dict[str, Path]):
    """``sim._x`` / ``self.sim._x`` / ``run.sim._x`` outside dem_core.simulation."""
    for mod, path in mods.items():
        if mod == "dem_core.simulation":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                owner = node.value
                name = owner.id if isinstance(owner, ast.Name) else \
                    owner.attr if isinstance(owner, ast.Attribute) else ""
                if name == "sim":
                    yield f"{mod}:{node.lineno}: sim.{node.attr}"


def test_no_module_reads_the_simulations_private_fields(tmp_path):
    """Checkpoints, measures, the monitor, the time step and every plugin go through the
    simulation's public members and the state of the objects it delegates to (walls,
    interactions, contact tables)."""
    mods = _modules()
    reads = list(_private_attribute_reads(mods))
    assert reads == []
    # the finder finds one
    probe = tmp_path / "probe.py"
    probe.write_text("def f(sim):\n    return sim._tab\n", encoding="utf-8")
    assert list(_private_attribute_reads({"probe": probe})) == ["probe:2: sim._tab"]


def test_the_simulation_keeps_the_step_and_delegates_the_rest():
    """Walls, interactions and contact tables live in modules of their own."""
    text = (ROOT / "dem_core" / "simulation.py").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 400
    _, edges, _ = _graph()
    assert {"dem_core.walls", "dem_core.interactions", "dem_core.contacts",
            "dem_core.monitor", "dem_core.timestep"} <= edges["dem_core.simulation"]
