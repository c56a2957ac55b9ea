"""Plugin discovery through entry points (one group per category, pluggy/pygments style).

Groups (a third-party distribution registers its plugins exactly like the built-ins in
this project's ``pyproject.toml``)::

    [project.entry-points."dem_core.contact_models"]
    my_law = "my_package.my_module:MyLaw"

* ``dem_core.contact_models``: contact laws (a pair kernel, optionally a wall kernel);
* ``dem_core.boundaries``: walls, membranes, anything that adds boundary conditions;
* ``dem_core.protocols``: test protocols that drive a scene through stages;
* ``dem_core.executors``: engines for batches of independent runs (:mod:`dem_core.executor`).

:func:`list_plugins` reads names from package metadata and imports nothing.
:func:`load` imports only the plugin asked for and checks it against its interface,
raising :class:`PluginError` that names the plugin and what it lacks.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata

GROUPS = {
    "contact_model": "dem_core.contact_models",
    "boundary": "dem_core.boundaries",
    "protocol": "dem_core.protocols",
    "executor": "dem_core.executors",
}

#: attribute -> description, checked when a plugin is loaded
INTERFACES: dict[str, dict[str, str]] = {
    "contact_model": {
        "name": "str, the keyword used in scenarios",
        "Params": "pydantic BaseModel subclass with the per-group-pair parameters",
        "history_width": "int >= 0, history values kept per contact",
        "n_coefficients": "int, length of the packed coefficient row",
        "pack": "callable(Params) -> numpy row of n_coefficients floats",
        "stiffness": "callable(row, r_i, r_j or None) -> (k_n, k_t, k_bend, k_twist)",
        "pair_kernel": "numba kernel (contacts, particles, table, model_of, model_id, dt, out)",
        "wall_kernel": "numba kernel (contacts, particles, walls, table, model_of, model_id, "
                       "dt, out), or None",
    },
    "boundary": {
        "name": "str",
        "Params": "pydantic BaseModel subclass",
        "setup": "callable(simulation, params) -> handle",
    },
    "protocol": {
        "name": "str",
        "Params": "pydantic BaseModel subclass",
        "attach": "callable(simulation, params, boundaries) -> handle (see PROTOCOL_HANDLE)",
    },
    "executor": {
        "name": "str, the keyword of --executor",
        "map": "method (fn, items, progress=None) -> list of fn(item) in order",
        "close": "method (): release the workers",
    },
}


#: optional members of a plugin object, by category (used when present)
OPTIONAL: dict[str, dict[str, str]] = {
    "contact_model": {
        "pair_forces": "numba kernel (contacts, particles, table, model_of, model_id, out): the "
                       "force of each contact, for snapshots and Simulation.contact_forces()",
        "wall_forces": "the same for particle-wall contacts",
        "damping_ratio": "callable(row) -> zeta [-]: the dashpot's critical-damping ratio, which "
                         "lowers the critical time step by sqrt(1 + zeta^2) - zeta",
        "elastic_energy": "callable(pairs, hist, row, radius) -> [J]: energy stored in a bond "
                          "set (the energy monitor holds back in bonded scenes without it)",
    },
    "protocol": {
        "results_units": "{name: units} of the results the handle writes (calibrations check "
                         "their targets against it before any run)",
        "results_curves": "the names among results_units that are arrays",
        "summary": "names of the results that a sweep summary gives a mean and spread",
    },
}


#: what a protocol's handle may offer (every method optional); boundary handles may offer
#: ``series`` too (e.g. the membrane's specimen volume)
PROTOCOL_HANDLE = {
    "check_every": "int, steps between calls of ``criterion`` (default: the record interval)",
    "criterion": "callable(simulation) -> bool: the protocol's own stop criterion, ends "
                 "stages that say ``until_protocol: true``",
    "series": "callable(simulation) -> {name: (value, units)}: extra time-series columns",
    "results": "callable(simulation) -> {name: (value, units)}: headline results, written "
               "to /results and printed by demrun",
    "state": "callable() -> dict of JSON values: what a checkpoint must keep",
    "restore": "callable(dict): the inverse of ``state``",
}


class PluginError(LookupError):
    """A plugin is unknown, fails to import, or does not satisfy its interface."""


@dataclass(frozen=True)
class PluginInfo:
    category: str
    name: str
    target: str
    distribution: str
    version: str


def _entry_points(category: str):
    try:
        group = GROUPS[category]
    except KeyError:
        raise PluginError(f"unknown plugin category {category!r}; known: {sorted(GROUPS)}") from None
    return metadata.entry_points(group=group)


def list_plugins(category: str | None = None) -> list[PluginInfo]:
    """All registered plugins (nothing is imported)."""
    cats = [category] if category else list(GROUPS)
    out = []
    for cat in cats:
        for ep in _entry_points(cat):
            dist = ep.dist
            out.append(PluginInfo(cat, ep.name, ep.value,
                                  dist.metadata["Name"] if dist else "?",
                                  dist.version if dist else "?"))
    return sorted(out, key=lambda p: (p.category, p.name))


def names(category: str) -> list[str]:
    return sorted({ep.name for ep in _entry_points(category)})


_LOADED: dict[tuple[str, str], object] = {}


def load(category: str, name: str):
    """Import and check the plugin ``name`` of ``category``; cached per process."""
    key = (category, name)
    if key in _LOADED:
        return _LOADED[key]
    eps = [ep for ep in _entry_points(category) if ep.name == name]
    if not eps:
        known = ", ".join(names(category)) or "none installed"
        raise PluginError(
            f"no {category.replace('_', ' ')} plugin named {name!r} (entry point group "
            f"{GROUPS[category]!r}); known: {known}")
    if len(eps) > 1:
        where = ", ".join(f"{ep.value} ({ep.dist.metadata['Name'] if ep.dist else '?'})" for ep in eps)
        raise PluginError(f"{category} plugin {name!r} is registered more than once: {where}")
    ep = eps[0]
    try:
        obj = ep.load()
    except Exception as exc:  # report which plugin broke, keep the cause
        raise PluginError(f"{category} plugin {name!r} ({ep.value}) failed to import: {exc}") from exc
    check_interface(category, name, obj)
    _LOADED[key] = obj
    return obj


def check_interface(category: str, name: str, obj) -> None:
    """Raise :class:`PluginError` listing every missing or malformed attribute."""
    from pydantic import BaseModel

    problems = []
    for attr, what in INTERFACES[category].items():
        if not hasattr(obj, attr):
            problems.append(f"missing {attr!r} ({what})")
            continue
        val = getattr(obj, attr)
        if attr == "Params" and not (isinstance(val, type) and issubclass(val, BaseModel)):
            problems.append(f"'Params' must be a pydantic BaseModel subclass ({what})")
        elif attr in ("history_width", "n_coefficients") and not (isinstance(val, int) and val >= 0):
            problems.append(f"{attr!r} must be an int >= 0, got {val!r}")
        elif attr in ("pair_kernel", "wall_kernel"):
            if val is None and attr == "wall_kernel":
                continue
            if not hasattr(val, "py_func"):
                problems.append(f"{attr!r} must be a numba-jitted function ({what})")
        elif attr in ("pack", "stiffness", "setup", "attach", "map", "close") and not callable(val):
            problems.append(f"{attr!r} must be callable ({what})")
    if getattr(obj, "name", name) != name:
        problems.append(f"'name' is {getattr(obj, 'name')!r} but the entry point is {name!r}")
    if problems:
        raise PluginError(f"{category} plugin {name!r} does not satisfy the interface: "
                          + "; ".join(problems))
