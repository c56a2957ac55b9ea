"""The plugin contract, in one place: what a contact law, a boundary, a protocol, their
handles and an executor offer the core, and what the core offers them.

Each kind is a :class:`typing.Protocol` (for type checkers and ``isinstance``) and a
table of :class:`Member` rows (``MEMBERS[kind]``: name, required or optional, meaning
with units) that :func:`dem_core.registry.load` checks a plugin against when it is
imported.  :mod:`dem_core.plugin_check` (``demrun --check-plugins``, and
``tests/test_plugin_contract.py``) runs every registered plugin of every kind, built-in or
third-party, through the contract: it loads, its defaults validate, and it runs a tiny
scene (from its ``example``).

How the core and a plugin talk:

* parameters are a pydantic model (``Params``); a parameter naming a group or a
  boundary is declared with :data:`dem_core.params.Group` / ``BoundaryRef`` and checked
  against the scenario;
* a boundary's ``setup(simulation, params, context)`` gets a :class:`SetupContext`
  (the particles it brought, the handles set up before it) and returns a handle; the
  core removes a boundary by calling the handle's ``remove(simulation)``, never by
  setting attributes on it (:class:`BoundaryHandleBase` implements the default);
* a protocol finds the boundaries it drives by capability (:class:`PressureBoundary`,
  :class:`ServoBoundary`), not by attribute names;
* a contact law's wall kernel reports, per wall, the contact stiffness that servo walls
  use for their gain (``provides_wall_stiffness = True``).  A law without it may be used
  against walls, but not against a servo wall (refused before the run), and a servo
  wall pressed by contacts whose stiffness reads zero stops the run with the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable


class Member(NamedTuple):
    """One member of a plugin kind: ``kind`` is ``value`` (an attribute), ``callable``,
    ``kernel`` (a numba-jitted function), ``model`` (a pydantic BaseModel subclass) or
    ``int``."""

    name: str
    required: bool
    kind: str
    meaning: str


MEMBERS: dict[str, tuple[Member, ...]] = {
    "contact_model": (
        Member("name", True, "value", "str, the keyword of scenarios' contacts[].type"),
        Member("Params", True, "model", "pydantic BaseModel of the parameters of one group pair"),
        Member("history_width", True, "int", "values kept per contact between steps (>= 0)"),
        Member("n_coefficients", True, "int", "length of the packed coefficient row"),
        Member("pack", True, "callable", "(Params) -> numpy row of n_coefficients floats"),
        Member("stiffness", True, "callable",
               "(row, r_i [m], r_j [m] or None for a wall) -> (k_n [N/m], k_t [N/m], "
               "k_bend [N m/rad], k_twist [N m/rad]): an upper bound for the critical time step"),
        Member("pair_kernel", True, "kernel",
               "(contacts, particles, table, model_of, model_id, dt, out) -> None; see "
               "dem_core.kernels.pairs"),
        Member("wall_kernel", True, "kernel",
               "(contacts, particles, walls, table, model_of, model_id, dt, out), or None "
               "when the law does not act between particles and walls"),
        Member("provides_wall_stiffness", False, "value",
               "bool: the wall kernel adds (k_n [N/m], pressing normal force [N]) of each "
               "wall contact to out.wall_stiffness[t, w] (servo walls need it)"),
        Member("pair_forces", False, "kernel",
               "(contacts, particles, table, model_of, model_id, out): each contact's force "
               "[N], for snapshots and Simulation.contact_forces()"),
        Member("wall_forces", False, "kernel", "the same for particle-wall contacts"),
        Member("accounts_energy", False, "value",
               "bool: with the energy account open (out.stats has N_CONTACT_STATS_ENERGY "
               "columns) the kernels add each contact's friction and dashpot dissipation "
               "[J] and strain energy [J] (dem_core.kernels.pairs.count_energy)"),
        Member("energy_history", False, "int",
               "history values the law keeps after its history_width ones while the energy "
               "account is open (the contact tables are that much wider only then)"),
        Member("damping_ratio", False, "callable",
               "(row) -> zeta [-]: the dashpot's critical-damping ratio (the critical time "
               "step is lowered by sqrt(1 + zeta^2) - zeta)"),
        Member("accuracy_fraction", False, "callable",
               "(row) -> f [-]: the largest time step, as a fraction of 2/omega_n of each "
               "contact's normal mode, that keeps the law's accuracy the user asked for "
               "(inf: no such request); an automatic time step stays below it"),
        Member("elastic_energy", False, "callable",
               "(pairs, hist, row, radius) -> [J]: energy stored in a bond set (the energy "
               "monitor holds back in bonded scenes without it)"),
        Member("role", False, "value",
               "'contact' (default: a contacts entry of scenarios) or 'bond' (a bond law, "
               "used through Simulation.add_bonds by boundaries such as the membrane)"),
        Member("example", False, "value",
               "dict of parameters for the contract test's tiny scene (dem_core.plugin_check)"),
    ),
    "boundary": (
        Member("name", True, "value", "str, the keyword of scenarios' boundaries[].type"),
        Member("Params", True, "model", "pydantic BaseModel of the boundary's parameters"),
        Member("setup", True, "callable",
               "(simulation, params, context: SetupContext) -> handle (see BoundaryHandle)"),
        Member("particles", False, "callable",
               "(params) -> {'position' [m] (n, 3), 'radius' [m] (n,), 'density' [kg/m^3], "
               "'group' int}: particles the boundary is made of, added before the scene is "
               "built; their index range comes back as context.particles"),
        Member("removable", False, "value", "bool: a stage may remove it (default False)"),
        Member("Role", False, "model", "pydantic BaseModel of what a stage's walls entry may "
                                       "make of it (its handle then offers set_role)"),
        Member("check_role", False, "callable",
               "(params, role, scenario) -> [(field or key, message)]: whether a stage's role "
               "suits this boundary, run by --check"),
        Member("check_scene", False, "callable",
               "(params, scenario) -> [(key, message)]: checks that need the whole scenario, "
               "run by --check before anything is built"),
        Member("example", False, "value",
               "a scenario that uses it ('package:path.yaml' or a path), run a few steps per "
               "stage by the contract test (dem_core.plugin_check)"),
    ),
    "protocol": (
        Member("name", True, "value", "str, the keyword of the scenario's protocol.type"),
        Member("Params", True, "model", "pydantic BaseModel of the protocol's parameters"),
        Member("attach", True, "callable",
               "(simulation, params, boundaries: list of handles) -> handle (see ProtocolHandle)"),
        Member("results_units", False, "value",
               "{name: units} of the results its handle writes (calibrations check their "
               "targets against it before any run)"),
        Member("results_curves", False, "value", "the names among results_units that are arrays"),
        Member("summary", False, "value",
               "names of the results that a sweep summary gives a mean and spread"),
        Member("check_scene", False, "callable",
               "(params, scenario) -> [(key, message)], as for boundaries"),
        Member("example", False, "value", "a scenario that uses it, as for boundaries"),
        Member("particles", False, "callable",
               "(params, builder: SceneBuilder, scenario folder) -> pebbles added: particles "
               "the protocol makes before the scene is built (a sample's first layer)"),
        Member("adds_particles", False, "value",
               "True: the handle adds or removes bodies while the scene runs, so a checkpoint "
               "restores whatever number of them it holds"),
    ),
    "executor": (
        Member("name", True, "value", "str, the keyword of --executor"),
        Member("map", True, "callable", "(fn, items, progress=None) -> [fn(item) in order]"),
        Member("close", True, "callable", "(): release the workers"),
    ),
}

#: what a boundary's or a protocol's handle may offer (every member optional; the core
#: uses what is there)
HANDLE_MEMBERS: tuple[Member, ...] = (
    Member("check_every", False, "int", "steps between calls of criterion (protocols; "
                                        "default: the record interval)"),
    Member("criterion", False, "callable", "(simulation) -> bool: the protocol's stop "
                                           "criterion, ends stages with until_protocol: true"),
    Member("series", False, "callable", "(simulation) -> {name: (value, units)}: extra "
                                        "time-series columns"),
    Member("results", False, "callable", "(simulation) -> {name: (value, units)}: headline "
                                         "results, written to /results (protocols)"),
    Member("on_stage", False, "callable", "(simulation, stage index, stage name): called "
                                          "when a stage starts, after its changes (protocols)"),
    Member("set_role", False, "callable", "(simulation, role, boundaries): apply a stage's "
                                          "stages[].walls entry (boundaries whose plugin has "
                                          "a Role)"),
    Member("surface_triangles", False, "callable", "() -> (t, 3) int particle indices: "
                                                   "a triangulated surface made of the scene's "
                                                   "particles, outward winding (a membrane), "
                                                   "stored in snapshots"),
    Member("state", False, "callable", "() -> dict of JSON values: what a checkpoint keeps"),
    Member("restore", False, "callable", "(dict): the inverse of state"),
)


class ContactModel(Protocol):
    """A contact law (entry-point group ``dem_core.contact_models``)."""

    name: str
    Params: type
    history_width: int
    n_coefficients: int
    pair_kernel: Any
    wall_kernel: Any

    def pack(self, params) -> Any: ...

    def stiffness(self, row, r_i: float, r_j: float | None) -> tuple: ...


class SetupContext(NamedTuple):
    """What a boundary's ``setup`` gets besides the simulation and its parameters."""

    #: index range of the particles its ``particles(params)`` added (None without)
    particles: range | None
    #: handles of the boundaries set up before it, in scenario order (read only)
    boundaries: tuple


class Boundary(Protocol):
    """A boundary plugin (entry-point group ``dem_core.boundaries``)."""

    name: str
    Params: type

    def setup(self, simulation, params, context: SetupContext) -> BoundaryHandle: ...


@runtime_checkable
class BoundaryHandle(Protocol):
    """What ``setup`` returns; the core uses these members."""

    #: index of the rigid wall it owns in the simulation's wall arrays, or None
    index: int | None

    @property
    def removed(self) -> bool:
        """True once the boundary has been taken out of the scene."""

    def remove(self, simulation) -> None:
        """Take the boundary out of the scene (its hooks and its wall)."""


class BoundaryHandleBase:
    """Default :class:`BoundaryHandle` members: a handle that subclasses it owns the wall
    ``index`` (or none) and the hooks it registered; ``remove`` takes both away."""

    index: int | None = None
    _removed: bool = False

    @property
    def removed(self) -> bool:
        return self._removed

    def remove(self, simulation) -> None:
        simulation.remove_hooks_of(self)
        if self.index is not None:
            simulation.remove_wall(self.index)
        self._removed = True


@runtime_checkable
class PressureBoundary(Protocol):
    """A boundary that applies a confining pressure (the membrane)."""

    #: the pressure applied now [Pa] (a protocol's pressure servo may change it)
    applied_pressure: float

    @property
    def target_pressure(self) -> float:
        """The confining pressure asked for [Pa]."""

    def measured_pressure(self) -> float:
        """The confining pressure the specimen feels [Pa]."""

    def volume(self) -> float:
        """The specimen volume it encloses [m^3]."""


@runtime_checkable
class ServoBoundary(Protocol):
    """A wall that can hold a normal stress (a rigid wall with a servo)."""

    #: its servo settings (target stress [Pa], tolerance [-], ...), None when not servo-held
    servo: Any
    #: the last measured normal stress [Pa] (compression positive)
    sigma: float

    @property
    def converged(self) -> bool:
        """The stress is within the servo's tolerance of its target."""


class ProtocolPlugin(Protocol):
    """A test protocol (entry-point group ``dem_core.protocols``)."""

    name: str
    Params: type

    def attach(self, simulation, params, boundaries: list) -> Any: ...


class ExecutorPlugin(Protocol):
    """An executor class (entry-point group ``dem_core.executors``), constructed as
    ``cls(workers=None, scheduler=None)``."""

    name: ClassVar[str]

    def map(self, fn: Callable, items: Iterable, progress: Callable[[], None] | None = None
            ) -> list: ...

    def close(self) -> None: ...


def live(handles, capability) -> list:
    """The handles among ``handles`` that offer ``capability`` and are not removed."""
    return [h for h in handles if isinstance(h, capability) and not getattr(h, "removed", False)]


def check(category: str, obj) -> list[str]:
    """Problems of ``obj`` against ``MEMBERS[category]`` (empty: it satisfies it)."""
    from pydantic import BaseModel

    problems = []
    for m in MEMBERS[category]:
        if not hasattr(obj, m.name):
            if m.required:
                problems.append(f"missing {m.name!r} ({m.meaning})")
            continue
        val = getattr(obj, m.name)
        if m.kind == "model" and not (isinstance(val, type) and issubclass(val, BaseModel)):
            problems.append(f"{m.name!r} must be a pydantic BaseModel subclass ({m.meaning})")
        elif m.kind == "int" and not (isinstance(val, int) and not isinstance(val, bool)
                                      and val >= 0):
            problems.append(f"{m.name!r} must be an int >= 0, got {val!r}")
        elif m.kind == "kernel" and val is not None and not hasattr(val, "py_func"):
            problems.append(f"{m.name!r} must be a numba-jitted function ({m.meaning})")
        elif m.kind == "kernel" and val is None and m.name == "pair_kernel":
            problems.append(f"'pair_kernel' must be a numba-jitted function ({m.meaning})")
        elif m.kind == "callable" and not callable(val):
            problems.append(f"{m.name!r} must be callable ({m.meaning})")
        elif m.name == "provides_wall_stiffness" and not isinstance(val, bool):
            problems.append(f"'provides_wall_stiffness' must be True or False, got {val!r}")
    if category == "contact_model" and getattr(obj, "wall_kernel", None) is not None \
            and not hasattr(obj, "provides_wall_stiffness"):
        problems.append("a law with a wall kernel must declare provides_wall_stiffness (True "
                        "when its wall kernel adds each contact's k_n and normal force to "
                        "out.wall_stiffness, as dem_core.kernels.pairs describes; False "
                        "otherwise, and servo walls then refuse it)")
    return problems
