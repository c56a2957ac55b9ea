"""The core's scenario schema (pydantic v2, unknown keys rejected), SI units throughout.

Validation runs in two stages (:func:`validate`): first these core fields, then each named
plugin's own ``Params`` (boundaries, contact models, the protocol).  Every error is
reported as ``FILE:LINE: key.path: what is wrong; what is allowed``.
"""

from __future__ import annotations

import math
import typing
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dem_core import registry
from dem_core.scenario.loader import ScenarioError

Vector = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _radius_scale(v: float, key: str) -> float:
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{key} must be a finite length > 0 [m]")
    if v > 5.0:
        raise ValueError(f"{key} = {v} m is larger than 5 m: scenarios are in SI units (metres); "
                         f"if you meant millimetres write {v / 1000:g}")
    return v


def _density_scale(v: float) -> float:
    if not (v > 0 and math.isfinite(v)):
        raise ValueError("density must be > 0 [kg/m^3]")
    if v < 50.0:
        raise ValueError(f"density = {v} kg/m^3 is below 50: scenarios are in SI units; "
                         f"if you meant g/cm^3 write {v * 1000:g}")
    if v > 30000.0:
        raise ValueError(f"density = {v} kg/m^3 is above any solid's (30000)")
    return v


class _ParticleBase(_Strict):
    group: str = Field(..., description="group name (declared under 'groups')")
    density: float = Field(..., description="[kg/m^3]")
    velocity: Vector = Field((0.0, 0.0, 0.0), description="initial velocity [m/s]")

    _density = field_validator("density")(lambda cls, v: _density_scale(v))


class ExplicitParticles(_ParticleBase):
    """Spheres at given centres."""

    kind: Literal["explicit"]
    positions: list[Vector] = Field(..., min_length=1, description="centres [m]")
    radius: float = Field(..., description="[m]")
    velocities: list[Vector] | None = Field(None, description="one per sphere [m/s]")

    _r = field_validator("radius")(lambda cls, v: _radius_scale(v, "radius"))

    @model_validator(mode="after")
    def _check(self):
        if self.velocities is not None and len(self.velocities) != len(self.positions):
            raise ValueError(f"velocities has {len(self.velocities)} entries for "
                             f"{len(self.positions)} positions")
        return self


class LatticeParticles(_ParticleBase):
    """Spheres on a cubic lattice, optionally jittered (seeded)."""

    kind: Literal["lattice"]
    counts: tuple[int, int, int] = Field(..., description="spheres along x, y, z")
    spacing: float = Field(..., description="centre distance [m]")
    origin: Vector = Field((0.0, 0.0, 0.0), description="centre of the first sphere [m]")
    radius: float = Field(..., description="[m]")
    jitter: float = Field(0.0, ge=0, description="uniform jitter amplitude [m]")
    seed: int = 0

    _r = field_validator("radius")(lambda cls, v: _radius_scale(v, "radius"))

    @model_validator(mode="after")
    def _check(self):
        if any(c < 1 for c in self.counts):
            raise ValueError("counts must be >= 1 along every axis")
        if self.spacing - 2 * self.jitter < 2 * self.radius * (1 - 1e-9):
            raise ValueError(f"spacing {self.spacing} m minus twice the jitter is less than the "
                             f"diameter {2 * self.radius} m: neighbouring spheres would overlap")
        return self


class FileParticles(_ParticleBase):
    """Spheres read from a text file of ``x y z`` or ``x y z r`` lines [m]."""

    kind: Literal["file"]
    path: str = Field(..., description="relative to the scenario file")
    radius: float | None = Field(None, description="[m], if the file has no radius column")


class _RandomFill(_ParticleBase):
    count: int = Field(..., gt=0, description="number of spheres")
    radius_min: float = Field(..., description="[m]")
    radius_max: float = Field(..., description="[m] (radii uniform in [min, max])")
    seed: int = 0
    attempts: int = Field(2000, gt=0, description="tries per sphere before giving up")

    _r1 = field_validator("radius_min")(lambda cls, v: _radius_scale(v, "radius_min"))
    _r2 = field_validator("radius_max")(lambda cls, v: _radius_scale(v, "radius_max"))

    @model_validator(mode="after")
    def _order(self):
        if self.radius_max < self.radius_min:
            raise ValueError("radius_max must be >= radius_min")
        return self


class RandomBoxParticles(_RandomFill):
    """Non-overlapping spheres at random in a box (random sequential addition, seeded)."""

    kind: Literal["random_box"]
    box_min: Vector = Field(..., description="[m]")
    box_max: Vector = Field(..., description="[m]")

    @model_validator(mode="after")
    def _box(self):
        if any(b - a < 2 * self.radius_max for a, b in zip(self.box_min, self.box_max)):
            raise ValueError("the box is thinner than the largest diameter along some axis")
        return self


class RandomCylinderParticles(_RandomFill):
    """Non-overlapping spheres at random in a vertical cylinder (seeded)."""

    kind: Literal["random_cylinder"]
    center: tuple[float, float] = Field((0.0, 0.0), description="axis position (x, y) [m]")
    cylinder_radius: float = Field(..., gt=0, description="[m]")
    z_min: float = Field(..., description="[m]")
    z_max: float = Field(..., description="[m]")

    @model_validator(mode="after")
    def _cyl(self):
        if self.cylinder_radius < self.radius_max or self.z_max - self.z_min < 2 * self.radius_max:
            raise ValueError("the cylinder is smaller than the largest sphere")
        return self


class BoxContainer(_Strict):
    shape: Literal["box"]
    box_min: Vector = Field(..., description="[m]")
    box_max: Vector = Field(..., description="[m]")

    @model_validator(mode="after")
    def _box(self):
        if any(b <= a for a, b in zip(self.box_min, self.box_max)):
            raise ValueError("box_max must exceed box_min along every axis")
        return self


class CylinderContainer(_Strict):
    shape: Literal["cylinder"]
    center: tuple[float, float] = Field((0.0, 0.0), description="axis position (x, y) [m]")
    radius: float = Field(..., description="[m]")
    z_min: float = Field(..., description="[m]")
    z_max: float = Field(..., description="[m]")

    _r = field_validator("radius")(lambda cls, v: _radius_scale(v, "radius"))

    @model_validator(mode="after")
    def _z(self):
        if self.z_max <= self.z_min:
            raise ValueError("z_max must exceed z_min")
        return self


class GradationSpec(_Strict):
    sizes: list[float] = Field(..., min_length=2, description="sieve sizes [m], ascending")
    passing: list[float] = Field(..., min_length=2,
                                 description="mass fraction passing each size (0..1), ending at 1")

    @model_validator(mode="after")
    def _curve(self):
        from dem_core.shapes.gradation import Gradation

        Gradation(tuple(self.sizes), tuple(self.passing))  # its checks, its messages
        return self


class ClumpParticles(_ParticleBase):
    """Clumps (rigid agglomerates of pebbles) from template files (``demrun clump``),
    scaled to sizes from a gradation and placed without overlap in a container (seeded
    random sequential addition at the pebble level).  The density applies to the clast
    volume (the template's mesh volume), not to the overlapping pebbles."""

    kind: Literal["clumps"]
    templates: list[str] = Field(..., min_length=1,
                                 description="template files (*.clump.h5), relative to the "
                                             "scenario file; each clump uses one at random")
    container: BoxContainer | CylinderContainer = Field(..., discriminator="shape")
    solid_volume: float | None = Field(None, gt=0, description="total clast volume to place "
                                                               "[m^3] (or give 'count')")
    count: int | None = Field(None, gt=0, description="number of clumps (or 'solid_volume')")
    gradation: Literal["arema_no3"] | GradationSpec | None = Field(
        None, description="sizes (equivalent diameters) from a sieve curve; needs "
                          "solid_volume.  Without one every clump has 'size'")
    size: float | None = Field(None, description="equivalent diameter of every clump [m] "
                                                 "(default: the template's own)")
    seed: int = 0
    attempts: int = Field(2000, gt=0, description="tries per clump before giving up")

    _s = field_validator("size")(lambda cls, v: v if v is None else _radius_scale(v, "size"))

    @model_validator(mode="after")
    def _amount(self):
        if (self.solid_volume is None) == (self.count is None):
            raise ValueError("give either solid_volume [m^3] or count, not both and not neither")
        if self.gradation is not None and self.solid_volume is None:
            raise ValueError("a gradation is a mass distribution: give solid_volume [m^3] "
                             "instead of count")
        if self.gradation is not None and self.size is not None:
            raise ValueError("give either a gradation or one 'size', not both")
        return self


class SingleClump(_ParticleBase):
    """One clump from a template file, placed where given: for the calibration tests (the
    sliding test lays a clast on its flattest face, :func:`dem_core.shapes.clump.resting_face`).
    With ``face: down`` (or ``up``) the clump is turned so that face points down (up), its
    centre of mass is above (below) ``position`` [x, y] and the face plane is at height
    ``position[2]``; with ``face: none`` ``position`` is the centre of mass and
    ``orientation`` the quaternion (w, x, y, z), body frame to world."""

    kind: Literal["clump"]
    template: str = Field(..., description="template file (*.clump.h5), relative to the scenario")
    size: float | None = Field(None, description="equivalent diameter [m] (default: the template's)")
    position: Vector = Field(..., description="[m], see 'face'")
    face: Literal["down", "up", "none"] = Field("down", description="lay it on its flattest "
                                                                     "face, face up, or as given")
    orientation: tuple[float, float, float, float] = Field((1.0, 0.0, 0.0, 0.0),
                                                           description="with face: none")
    _s = field_validator("size")(lambda cls, v: v if v is None else _radius_scale(v, "size"))


ParticleSpec = Annotated[ExplicitParticles | LatticeParticles | FileParticles | RandomBoxParticles
                         | RandomCylinderParticles | ClumpParticles | SingleClump,
                         Field(discriminator="kind")]


class PluginSpec(_Strict):
    type: str = Field(..., description="plugin name (entry point)")
    params: dict = Field(default_factory=dict, description="the plugin's own parameters")


class ContactSpec(PluginSpec):
    between: list[tuple[str, str]] | Literal["all"] = Field(
        "all", description="group pairs this model acts between")


class StageSpec(_Strict):
    name: str
    steps: int | None = Field(None, gt=0, description="stop after this many steps")
    time: float | None = Field(None, gt=0, description="stop after this simulated time [s]")
    unbalanced_force_ratio: float | None = Field(
        None, gt=0, description="stop once the unbalanced-force ratio is below this [-]")
    until_protocol: bool = Field(
        False, description="also stop when the scenario's protocol says its own criterion "
                           "holds (e.g. servo_compression: stresses at target and equilibrium)")
    gravity: Vector | None = Field(None, description="gravity from this stage on [m/s^2]")
    contact_params: dict[int, dict] = Field(
        default_factory=dict,
        description="from this stage on, contacts.N gets these parameters (merged into its "
                    "params, checked by the plugin), e.g. {0: {friction_coefficient: 0.1}}")
    add_boundaries: list[PluginSpec] = Field(default_factory=list,
                                             description="boundaries added at the stage start")
    remove_boundaries: list[int] = Field(
        default_factory=list,
        description="indices of boundaries removed at the stage start (the scenario's "
                    "'boundaries' first, then those added by stages, in order)")

    @model_validator(mode="after")
    def _check(self):
        if self.steps is None and self.time is None:
            raise ValueError("a stage needs a limit: 'steps' or 'time' (and optionally "
                             "'unbalanced_force_ratio' to stop earlier)")
        return self


class OutputSpec(_Strict):
    record_every: int = Field(100, gt=0, description="steps between time-series records")
    snapshot_every: int = Field(0, ge=0, description="steps between snapshots (0: stage ends only)")
    contact_forces: bool = Field(False, description="store every force-carrying contact (pair, "
                                                    "point [m], normal, force [N]) in snapshots")
    flush_seconds: float = Field(10.0, gt=0, description="longest wall time between file writes [s]")
    checkpoint_every: int = Field(10000, ge=0, description="steps between checkpoints (0: only "
                                                          "when a run is stopped); a run that "
                                                          "blows up keeps the last one")


class SweepSpec(_Strict):
    """Independent runs of the same scene, one per value of one key (the 20 measured slip
    angles of a sliding test, the four confining pressures of a triaxial series).  Each
    run is a whole scene in ``OUT/NN_KEY=VALUE/``; ``OUT/results.h5`` gathers their
    results (one entry per value, with mean and spread)."""

    key: str = Field(..., min_length=1, description="dotted key path, as for --set, e.g. "
                                                   "protocol.params.slope_angle")
    values: list[float | int | str] = Field(..., min_length=1, description="one run each")

    @field_validator("key")
    @classmethod
    def _key(cls, v):
        parts = v.split(".")
        if any(p == "" for p in parts):
            raise ValueError(f"sweep.key {v!r} has an empty part; write e.g. protocol.params.slope_angle")
        if parts[0] in ("sweep", "name"):
            raise ValueError(f"sweep.key cannot change {parts[0]!r}")
        return v


class Scenario(_Strict):
    """A scene and the stages it runs through."""

    name: str
    description: str = ""
    groups: list[str] = Field(..., min_length=1, description="group names; ids in this order")
    time_step: float | Literal["auto"] = Field("auto", description="[s] or 'auto'")
    safety_factor: float = Field(0.25, gt=0, le=1)
    force_time_step: bool = False
    gravity: Vector = Field((0.0, 0.0, 0.0), description="[m/s^2]")
    local_damping: float = Field(0.0, ge=0, lt=1, description="Cundall alpha [-]")
    threads: int = Field(1, ge=1)
    skin: float | None = Field(None, gt=0, description="Verlet skin [m]")
    particles: list[ParticleSpec] = Field(default_factory=list, description="may be empty "
                                          "when a boundary brings the particles (a strip)")
    boundaries: list[PluginSpec] = Field(default_factory=list)
    contacts: list[ContactSpec] = Field(..., min_length=1)
    stages: list[StageSpec] = Field(..., min_length=1)
    protocol: PluginSpec | None = None
    outputs: OutputSpec = Field(default_factory=OutputSpec)
    sweep: SweepSpec | None = Field(None, description="run the scene once per value of a key")

    @field_validator("time_step")
    @classmethod
    def _dt(cls, v):
        if v != "auto" and not (isinstance(v, float | int) and v > 0):
            raise ValueError("time_step must be 'auto' or a time > 0 [s]")
        return v

    @model_validator(mode="after")
    def _groups_known(self):
        known = set(self.groups)
        if len(known) != len(self.groups):
            raise ValueError("group names must be unique")
        for k, p in enumerate(self.particles):
            if p.group not in known:
                raise ValueError(f"particles.{k}.group {p.group!r} is not declared; "
                                 f"groups: {', '.join(self.groups)}")
        n_boundaries = len(self.boundaries)
        removed: set[int] = set()
        for k, st in enumerate(self.stages):
            for n in st.contact_params:
                if not 0 <= n < len(self.contacts):
                    raise ValueError(f"stages.{k}.contact_params: there is no contacts.{n} "
                                     f"(the scenario has {len(self.contacts)} contact entries)")
            for n in st.remove_boundaries:
                if not 0 <= n < n_boundaries or n in removed:
                    raise ValueError(f"stages.{k}.remove_boundaries: boundary {n} does not exist "
                                     f"at that stage (0..{n_boundaries - 1}, removed: "
                                     f"{sorted(removed) or 'none'})")
                removed.add(n)
            n_boundaries += len(st.add_boundaries)
        for k, st in enumerate(self.stages):
            if st.until_protocol and self.protocol is None:
                raise ValueError(f"stages.{k}.until_protocol: the scenario names no 'protocol' "
                                 "whose criterion could end the stage; add a 'protocol' "
                                 "section or remove until_protocol")
        for k, c in enumerate(self.contacts):
            if c.between != "all":
                for pair in c.between:
                    for g in pair:
                        if g not in known:
                            raise ValueError(f"contacts.{k}.between names group {g!r}, which "
                                             f"is not declared; groups: {', '.join(self.groups)}")
        return self


# ---------------------------------------------------------------- error reporting
def _resolve(loc, data):
    """Map a pydantic error location to a path in the data (dropping union tags)."""
    path, node = [], data
    for el in loc:
        if isinstance(node, dict) and el in node:
            path.append(el)
            node = node[el]
        elif isinstance(node, list) and isinstance(el, int) and el < len(node):
            path.append(el)
            node = node[el]
        elif isinstance(node, dict) and isinstance(el, str) and el not in node:
            # a missing or unknown key, or a discriminated union's tag
            if el in {str(node.get("kind")), str(node.get("type"))}:
                continue
            path.append(el)
            node = None
        else:
            continue
    return tuple(path)


def _allowed_keys(model, loc):
    """Field names allowed where ``loc`` points (for 'unknown key' errors)."""
    tp = model
    for el in loc[:-1]:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
            origin = typing.get_origin(tp)
        if origin in (list, tuple):
            tp = typing.get_args(tp)[0]
            continue
        if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
            members = [a for a in typing.get_args(tp) if isinstance(a, type) and issubclass(a, BaseModel)]
            tag = [m for m in members if "kind" in m.model_fields
                   and el in typing.get_args(m.model_fields["kind"].annotation)]
            if tag:
                tp = tag[0]
                continue
            if len(members) == 1:
                tp = members[0]
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if el in tp.model_fields:
                tp = tp.model_fields[el].annotation
                if typing.get_origin(tp) is typing.Union:
                    args = [a for a in typing.get_args(tp) if a is not type(None)]
                    tp = args[0] if len(args) == 1 else tp
    origin = typing.get_origin(tp)
    if origin is Annotated:
        tp = typing.get_args(tp)[0]
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return sorted(tp.model_fields)
    return None


def format_errors(err: ValidationError, data, lines, source, model, prefix=()) -> str:
    out = []
    for e in err.errors():
        loc = tuple(prefix) + tuple(e["loc"])
        path = _resolve(loc, data)
        line = None
        for k in range(len(path), -1, -1):
            if path[:k] in lines:
                line = lines[path[:k]]
                break
        key = ".".join(map(str, path)) or "(top level)"
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            allowed = _allowed_keys(model, tuple(e["loc"]))
            msg = "unknown key" + (f"; allowed here: {', '.join(allowed)}" if allowed else "")
        elif e["type"] == "missing":
            msg = "required key is missing"
        elif e["type"] == "union_tag_invalid":
            msg = f"unknown kind {e.get('input', {}).get('kind')!r}; " + e["msg"].split(";")[0] \
                if isinstance(e.get("input"), dict) else msg
        out.append(f"{source}:{line if line else '?'}: {key}: {msg}")
    return "\n".join(out)


def validate(data: dict, lines: dict, source: str = "<scenario>") -> tuple[Scenario, dict]:
    """Two-stage validation.  Returns the core model and the validated plugin parameters
    ({key path: Params instance}); raises :class:`ScenarioError` with every problem."""
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_errors(err, data, lines, source, Scenario)) from None
    problems, plugin_params = [], {}
    specs = [(("boundaries", k), "boundary", s) for k, s in enumerate(sc.boundaries)]
    specs += [(("contacts", k), "contact_model", s) for k, s in enumerate(sc.contacts)]
    for k, st in enumerate(sc.stages):
        specs += [(("stages", k, "add_boundaries", m), "boundary", s)
                  for m, s in enumerate(st.add_boundaries)]
        for n, extra in st.contact_params.items():
            merged = PluginSpec(type=sc.contacts[n].type, params={**sc.contacts[n].params, **extra})
            specs.append((("stages", k, "contact_params", n), "contact_model", merged))
    if sc.protocol is not None:
        specs.append((("protocol",), "protocol", sc.protocol))
    for base, category, spec in specs:
        try:
            plugin = registry.load(category, spec.type)
        except registry.PluginError as exc:
            line = lines.get(base + ("type",), lines.get(base, "?"))
            problems.append(f"{source}:{line}: {'.'.join(map(str, base + ('type',)))}: {exc}")
            continue
        params = dict(spec.params)
        bad = False
        for gk in [k for k in params if k == "group" or str(k).endswith("_group")]:
            if not isinstance(params[gk], str):
                continue
            if params[gk] not in sc.groups:
                line = lines.get(base + ("params", gk), "?")
                problems.append(f"{source}:{line}: {'.'.join(map(str, base))}.params.{gk}: group "
                                f"{params[gk]!r} is not declared; groups: {', '.join(sc.groups)}")
                bad = True
                continue
            params[gk] = sc.groups.index(params[gk])
        if bad:
            continue
        try:
            plugin_params[base] = plugin.Params.model_validate(params)
        except ValidationError as err:
            # stage contact_params are merged into contacts.N: report them where they stand
            prefix = base if base[0] == "stages" and base[2] == "contact_params" else base + ("params",)
            problems.append(format_errors(err, data, lines, source, plugin.Params, prefix=prefix))
    if problems:
        raise ScenarioError("\n".join(problems))
    return sc, plugin_params


def check_file(path: str | Path, overrides: list[str] = ()) -> tuple[Scenario, dict]:
    """Load, override and validate a scenario file (nothing runs)."""
    from dem_core.scenario.loader import apply_overrides, load_file

    data, lines = load_file(path)
    apply_overrides(data, list(overrides))
    sc, params = validate(data, lines, str(path))
    for k, p in enumerate(sc.particles):
        if isinstance(p, FileParticles):
            f = Path(path).parent / p.path
            if not f.is_file():
                line = lines.get(("particles", k, "path"), "?")
                raise ScenarioError(f"{path}:{line}: particles.{k}.path: file {str(f)!r} does not "
                                    "exist (paths are relative to the scenario file)")
        if isinstance(p, SingleClump):
            f = Path(path).parent / p.template
            if not f.is_file():
                line = lines.get(("particles", k, "template"), "?")
                raise ScenarioError(
                    f"{path}:{line}: particles.{k}.template: template file {str(f)!r} does not "
                    "exist (paths are relative to the scenario file; make one with: demrun "
                    "clump MESH --distance 100 --ratio 0.2 --out DIR)")
        if isinstance(p, ClumpParticles):
            for m, name in enumerate(p.templates):
                f = Path(path).parent / name
                if not f.is_file():
                    line = lines.get(("particles", k, "templates", m), "?")
                    raise ScenarioError(
                        f"{path}:{line}: particles.{k}.templates.{m}: template file {str(f)!r} "
                        "does not exist (paths are relative to the scenario file; make one "
                        "with: demrun clump MESH --distance 100 --ratio 0.2 --out DIR)")
    return sc, params
