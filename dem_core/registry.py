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

#: the contract of each kind (required and optional members, their meaning and units)
#: lives in :mod:`dem_core.contract`; these views of it are kept for readers of the registry
def _table(required: bool) -> dict[str, dict[str, str]]:
    from dem_core.contract import MEMBERS

    return {cat: {m.name: m.meaning for m in members if m.required == required}
            for cat, members in MEMBERS.items()}


INTERFACES = _table(True)
OPTIONAL = _table(False)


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
    """Raise :class:`PluginError` listing every missing or malformed member (the contract
    of :mod:`dem_core.contract`)."""
    from dem_core.contract import check

    problems = check(category, obj)
    if getattr(obj, "name", name) != name:
        problems.append(f"'name' is {getattr(obj, 'name')!r} but the entry point is {name!r}")
    if problems:
        raise PluginError(f"{category} plugin {name!r} does not satisfy the interface "
                          "(dem_core.contract): " + "; ".join(problems))
