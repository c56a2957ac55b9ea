"""The core's scenario schema (pydantic v2, unknown keys rejected), SI units throughout.

Validation runs in two stages (:func:`validate`): first these core fields, then each named
plugin's own ``Params`` (boundaries, contact models, the protocol).  Every error is
reported as ``FILE:LINE: key.path: what is wrong; what is allowed``.
"""

from __future__ import annotations

import math
import types
import typing
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dem_core import registry
from dem_core.limits import (
    GRAVITY_LIMIT,
    RADIUS_LIMIT,
    RADIUS_MIN,
    SPEED_LIMIT,
    check_coordinates,
    check_particle_count,
)
from dem_core.scenario.loader import ScenarioError

Vector = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# ---------------------------------------------------------------- numbers
_TEXT_NON_FINITE = {"nan", ".nan", "inf", ".inf", "+inf", "-inf", "+.inf", "-.inf",
                    "infinity", "-infinity", "+infinity"}


def _unwrap(tp):
    """(plain type, allows infinity) of an annotation: Annotated metadata read, Optional
    and unions kept as unions."""
    allow = False
    while typing.get_origin(tp) is Annotated:
        args = typing.get_args(tp)
        allow = allow or any(getattr(m, "allow_inf_nan", None) is True for m in args[1:])
        tp = args[0]
    return tp, allow


def _union_args(tp):
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return [a for a in typing.get_args(tp) if a is not type(None)]
    return [tp]


def _is_model(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _tag_of(model) -> tuple[str, set] | None:
    """(field name, values) of a model's Literal discriminator ('kind', 'shape', 'type')."""
    for name in ("kind", "shape", "type"):
        f = model.model_fields.get(name)
        if f is not None and typing.get_origin(f.annotation) is Literal:
            return name, set(typing.get_args(f.annotation))
    return None


def _walk(tp, value, path, allow_inf, out) -> None:
    tp, allow = _unwrap(tp)
    allow_inf = allow_inf or allow
    members = _union_args(tp)
    if value is None:
        return
    numeric = any(m in (float, int) for m in members)
    if numeric and bool not in members:
        if isinstance(value, bool):
            out.append((path, f"must be a number, not the yes/no value {str(value).lower()} "
                              "(YAML reads yes/no, on/off and true/false as booleans)"))
            return
        if isinstance(value, float) and not math.isfinite(value) and not allow_inf:
            out.append((path, f"{value} is not allowed: give a finite number"))
            return
        if float in members and isinstance(value, str) and not allow_inf:
            try:
                as_float = float(value)
            except ValueError:
                as_float = 0.0  # not a number: pydantic says so (or another member takes it)
            if value.strip().lower() in _TEXT_NON_FINITE or not math.isfinite(as_float):
                out.append((path, f"{value!r} is not allowed: give a finite number"))
                return
    if isinstance(value, dict):
        models = [m for m in members if _is_model(m)]
        if len(models) > 1:  # a tagged union: the member the data names
            picked = []
            for m in models:
                tag = _tag_of(m)
                if tag and value.get(tag[0]) in tag[1]:
                    picked.append(m)
            models = picked
        if len(models) == 1:
            out.extend(number_problems(models[0], value, path))
            return
        for m in members:
            if typing.get_origin(m) is dict:
                vt = typing.get_args(m)[1] if len(typing.get_args(m)) == 2 else None
                if vt is not None:
                    for k, v in value.items():
                        _walk(vt, v, path + (k,), allow_inf, out)
                return
        return
    if isinstance(value, list | tuple):
        for m in members:
            origin = typing.get_origin(m)
            if origin in (list, tuple):
                args = typing.get_args(m)
                if origin is tuple and args and args[-1] is not Ellipsis:
                    if len(args) != len(value):
                        return  # the length is pydantic's to report
                    for k, (a, v) in enumerate(zip(args, value)):
                        _walk(a, v, path + (k,), allow_inf, out)
                else:
                    a = args[0] if args else typing.Any
                    for k, v in enumerate(value):
                        _walk(a, v, path + (k,), allow_inf, out)
                return


def number_problems(model: type[BaseModel], data, path: tuple = ()) -> list[tuple[tuple, str]]:
    """Booleans where a number is meant, and NaN or infinity anywhere a number goes
    (unless the field says ``allow_inf_nan=True``), in raw ``data`` for ``model``: a list
    of (key path, message).  Pydantic alone would read ``steps: yes`` as 1 step and, in a
    plugin's parameters, accept ``.nan``; this walk refuses both for every model, the
    core's and every plugin's alike."""
    out: list = []
    if not isinstance(data, dict):
        return out
    for key, value in data.items():
        f = model.model_fields.get(key) if isinstance(key, str) else None
        if f is None:
            continue  # unknown keys are pydantic's to report
        allow = any(getattr(m, "allow_inf_nan", None) is True for m in f.metadata)
        _walk(f.annotation, value, path + (key,), allow, out)
    return out


def number_errors(model, data, lines, source, prefix=()) -> list[str]:
    msgs = []
    for path, msg in number_problems(model, data, tuple(prefix)):
        line = next((lines[path[:k]] for k in range(len(path), -1, -1) if path[:k] in lines), "?")
        msgs.append(f"{source}:{line}: {'.'.join(map(str, path))}: {msg}")
    return msgs


def _radius_scale(v: float, key: str) -> float:
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{key} must be a finite length > 0 [m]")
    if v < RADIUS_MIN:
        raise ValueError(f"{key} = {v:g} m is below a micrometre: scenarios are in SI units "
                         "(metres)")
    if v > RADIUS_LIMIT:
        raise ValueError(f"{key} = {v} m is larger than {RADIUS_LIMIT:g} m: scenarios are in SI "
                         f"units (metres); if you meant millimetres write {v / 1000:g}")
    return v


def _gravity(v):
    if v is not None and math.sqrt(sum(x * x for x in v)) > GRAVITY_LIMIT:
        raise ValueError(f"|gravity| = {math.sqrt(sum(x * x for x in v)):.3g} m/s^2 is more than "
                         f"{GRAVITY_LIMIT:g} m/s^2 (1000 g): gravity is in m/s^2, e.g. [0, 0, -9.81]")
    return v


def _speeds(v, key: str):
    rows = v if v and isinstance(v[0], list | tuple) else [v]
    for row in rows:
        if math.sqrt(sum(x * x for x in row)) > SPEED_LIMIT:
            raise ValueError(f"{key}: an initial speed of {math.sqrt(sum(x * x for x in row)):.3g} "
                             f"m/s, more than {SPEED_LIMIT:g} m/s: velocities are in m/s")
    return v


#: scenario names become folder names (runs/NAME): one path component, printable
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.+=-]{0,99}$"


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

    _v = field_validator("velocity")(lambda cls, v: _speeds(v, "velocity"))

    _density = field_validator("density")(lambda cls, v: _density_scale(v))


class ExplicitParticles(_ParticleBase):
    """Spheres at given centres."""

    kind: Literal["explicit"]
    positions: list[Vector] = Field(..., min_length=1, description="centres [m]")
    radius: float = Field(..., description="[m]")
    velocities: list[Vector] | None = Field(None, description="one per sphere [m/s]")

    _vs = field_validator("velocities")(lambda cls, v: v if v is None else _speeds(v, "velocities"))

    _r = field_validator("radius")(lambda cls, v: _radius_scale(v, "radius"))
    _x = field_validator("positions")(lambda cls, v: check_coordinates(v, "positions"))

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

    _x = field_validator("origin")(lambda cls, v: check_coordinates(v, "origin"))

    @model_validator(mode="after")
    def _check(self):
        if any(c < 1 for c in self.counts):
            raise ValueError("counts must be >= 1 along every axis")
        n = math.prod(self.counts)
        check_particle_count(n, f"counts {list(self.counts)}")
        far = max(abs(o) + (c - 1) * self.spacing for o, c in zip(self.origin, self.counts))
        check_coordinates([far], "the lattice's far corner")
        if self.spacing - 2 * self.jitter < 2 * self.radius * (1 - 1e-9):
            raise ValueError(f"spacing {self.spacing} m minus twice the jitter is less than the "
                             f"diameter {2 * self.radius} m: neighbouring spheres would overlap")
        return self


class FileParticles(_ParticleBase):
    """Spheres read from a text file of ``x y z`` or ``x y z r`` lines [m]."""

    kind: Literal["file"]
    path: str = Field(..., description="relative to the scenario file")
    radius: float | None = Field(None, description="[m], if the file has no radius column")

    _r = field_validator("radius")(lambda cls, v: v if v is None else _radius_scale(v, "radius"))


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
        check_particle_count(self.count, f"count {self.count}")
        return self

    def region_volume(self) -> float:  # pragma: no cover - defined by the subclasses
        raise NotImplementedError

    def _room(self):
        """Refuse a count whose spheres cannot fit: a random fill reaches ~35 %."""
        v_min = self.count * 4.0 / 3.0 * math.pi * self.radius_min**3
        if v_min > 0.64 * self.region_volume():
            raise ValueError(f"{self.count} spheres of radius >= {self.radius_min:g} m are "
                             f"{v_min:.3g} m^3 of solid, more than the densest random packing "
                             f"(64 %) of the region's {self.region_volume():.3g} m^3: lower "
                             "'count' or enlarge the region")
        return self


class RandomBoxParticles(_RandomFill):
    """Non-overlapping spheres at random in a box (random sequential addition, seeded)."""

    kind: Literal["random_box"]
    box_min: Vector = Field(..., description="[m]")
    box_max: Vector = Field(..., description="[m]")

    _x1 = field_validator("box_min")(lambda cls, v: check_coordinates(v, "box_min"))
    _x2 = field_validator("box_max")(lambda cls, v: check_coordinates(v, "box_max"))

    @model_validator(mode="after")
    def _box(self):
        if any(b - a < 2 * self.radius_max for a, b in zip(self.box_min, self.box_max)):
            raise ValueError("the box is thinner than the largest diameter along some axis")
        return self._room()

    def region_volume(self) -> float:
        return math.prod(b - a for a, b in zip(self.box_min, self.box_max))


class RandomCylinderParticles(_RandomFill):
    """Non-overlapping spheres at random in a vertical cylinder (seeded)."""

    kind: Literal["random_cylinder"]
    center: tuple[float, float] = Field((0.0, 0.0), description="axis position (x, y) [m]")
    cylinder_radius: float = Field(..., gt=0, description="[m]")
    z_min: float = Field(..., description="[m]")
    z_max: float = Field(..., description="[m]")

    _x1 = field_validator("center")(lambda cls, v: check_coordinates(v, "center"))
    _x2 = field_validator("z_min")(lambda cls, v: check_coordinates(v, "z_min"))
    _x3 = field_validator("z_max")(lambda cls, v: check_coordinates(v, "z_max"))
    _x4 = field_validator("cylinder_radius")(lambda cls, v: check_coordinates(v, "cylinder_radius"))

    @model_validator(mode="after")
    def _cyl(self):
        if self.z_max <= self.z_min:
            raise ValueError(f"z_max {self.z_max:g} must exceed z_min {self.z_min:g} [m]")
        if self.cylinder_radius < self.radius_max or self.z_max - self.z_min < 2 * self.radius_max:
            raise ValueError(f"the cylinder (cylinder_radius {self.cylinder_radius:g} m, z_max - "
                             f"z_min = {self.z_max - self.z_min:g} m) is smaller than the largest "
                             f"sphere (radius_max {self.radius_max:g} m)")
        return self._room()

    def region_volume(self) -> float:
        return math.pi * self.cylinder_radius**2 * (self.z_max - self.z_min)


class BoxContainer(_Strict):
    shape: Literal["box"]
    box_min: Vector = Field(..., description="[m]")
    box_max: Vector = Field(..., description="[m]")

    _x1 = field_validator("box_min")(lambda cls, v: check_coordinates(v, "box_min"))
    _x2 = field_validator("box_max")(lambda cls, v: check_coordinates(v, "box_max"))

    @model_validator(mode="after")
    def _box(self):
        if any(b <= a for a, b in zip(self.box_min, self.box_max)):
            raise ValueError("box_max must exceed box_min along every axis")
        return self

    def volume(self) -> float:
        return math.prod(b - a for a, b in zip(self.box_min, self.box_max))


class CylinderContainer(_Strict):
    shape: Literal["cylinder"]
    center: tuple[float, float] = Field((0.0, 0.0), description="axis position (x, y) [m]")
    radius: float = Field(..., description="[m]")
    z_min: float = Field(..., description="[m]")
    z_max: float = Field(..., description="[m]")

    _r = field_validator("radius")(lambda cls, v: _radius_scale(v, "radius"))
    _x1 = field_validator("center")(lambda cls, v: check_coordinates(v, "center"))
    _x2 = field_validator("z_min")(lambda cls, v: check_coordinates(v, "z_min"))
    _x3 = field_validator("z_max")(lambda cls, v: check_coordinates(v, "z_max"))

    @model_validator(mode="after")
    def _z(self):
        if self.z_max <= self.z_min:
            raise ValueError("z_max must exceed z_min")
        return self

    def volume(self) -> float:
        return math.pi * self.radius**2 * (self.z_max - self.z_min)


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
        if self.solid_volume is not None and self.solid_volume > 0.74 * self.container.volume():
            raise ValueError(f"solid_volume {self.solid_volume:.4g} m^3 is more than the densest "
                             f"packing (74 %) of the container's {self.container.volume():.4g} "
                             "m^3: lower solid_volume (in m^3) or enlarge the container")
        if self.count is not None:
            check_particle_count(self.count, f"count {self.count} (clumps, one pebble each at least)")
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
    _x = field_validator("position")(lambda cls, v: check_coordinates(v, "position"))

    @field_validator("orientation")
    @classmethod
    def _q(cls, v):
        big = max(abs(x) for x in v)
        if big == 0.0 or math.sqrt(sum((x / big) ** 2 for x in v)) * big < 1e-12:
            raise ValueError(f"{list(v)} is not a rotation: a quaternion (w, x, y, z) must be "
                             "non-zero; [1, 0, 0, 0] keeps the template's frame")
        return v


ParticleSpec = Annotated[ExplicitParticles | LatticeParticles | FileParticles | RandomBoxParticles
                         | RandomCylinderParticles | ClumpParticles | SingleClump,
                         Field(discriminator="kind")]


class PluginSpec(_Strict):
    type: str = Field(..., description="plugin name (entry point)")
    params: dict = Field(default_factory=dict, description="the plugin's own parameters")


class ContactSpec(PluginSpec):
    between: list[tuple[str, str]] | Literal["all"] = Field(
        "all", description="group pairs this model acts between")

    @field_validator("between")
    @classmethod
    def _pairs(cls, v):
        if isinstance(v, list) and not v:
            raise ValueError("no group pair given: list the pairs this model acts between, "
                             "e.g. [[spheres, spheres], [spheres, walls]], or write 'all'")
        return v


class MassScalingSpec(_Strict):
    """Selective mass scaling (:mod:`dem_core.mass_scaling`): the bodies that hold the
    time step down are made heavier until the critical step is ``time_step_gain`` times
    the real masses' one; gravity acts on the scaled masses."""

    time_step_gain: float = Field(..., ge=1.0, le=100.0, allow_inf_nan=False,
                                  description="critical time step sought over the one with "
                                              "real masses (1: no scaling) [-]")
    groups: list[str] | None = Field(None, min_length=1, description="groups whose bodies "
                                     "may be scaled (default: every group)")


class StageSpec(_Strict):
    name: str
    steps: int | None = Field(None, gt=0, description="stop after this many steps")
    time: float | None = Field(None, gt=0, description="stop after this simulated time [s]")
    unbalanced_force_ratio: float | None = Field(
        None, gt=0, description="stop once the unbalanced-force ratio is below this [-]")
    until_protocol: bool = Field(
        False, description="also stop when the scenario's protocol says its own criterion "
                           "holds (e.g. servo_compression: stresses at target and equilibrium)")
    snapshot_every: int | None = Field(
        None, ge=0, description="steps between snapshots in this stage (default: "
                                "outputs.snapshot_every; 0: the stage's end only)")
    gravity: Vector | None = Field(None, description="gravity from this stage on [m/s^2]")
    _g = field_validator("gravity")(lambda cls, v: _gravity(v))
    mass_scaling: MassScalingSpec | None = Field(
        None, description="selective mass scaling from this stage on (a factor once given "
                          "stays), e.g. for the quasi-static stages after a gravity "
                          "deposition")
    contact_params: dict[int, dict] = Field(
        default_factory=dict,
        description="from this stage on, contacts.N gets these parameters (merged into its "
                    "params, checked by the plugin), e.g. {0: {friction_coefficient: 0.1}}; "
                    "a friction acts at once, a stiffness or restitution on the contacts "
                    "made after the stage starts (a contact keeps those it was born with)")
    add_boundaries: list[PluginSpec] = Field(default_factory=list,
                                             description="boundaries added at the stage start")
    remove_boundaries: list[int] = Field(
        default_factory=list,
        description="indices of boundaries removed at the stage start (the scenario's "
                    "'boundaries' first, then those added by stages, in order)")
    walls: dict[int, dict] = Field(
        default_factory=dict,
        description="from this stage on, boundary N takes this role (checked by its plugin's "
                    "Role), e.g. {4: {strain_rate: 0.01, against: 5}, 0: {servo: {...}}}; the "
                    "wall stays where it is")

    @field_validator("contact_params", "walls", mode="before")
    @classmethod
    def _unique_entries(cls, v):
        if isinstance(v, dict):
            seen = {}
            for key in v:
                try:
                    n = int(key)
                except (TypeError, ValueError):
                    continue  # pydantic says what is wrong with it
                if n in seen:
                    raise ValueError(f"entry {n} is given twice ({seen[n]!r} and {key!r})")
                seen[n] = key
        return v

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
    energy: bool = Field(False, description="keep the energy account (work of gravity, walls, "
                                            "boundaries; dissipation by friction, dashpots, "
                                            "damping; kinetic and strain energy; their balance) "
                                            "as energy_* time series and /results "
                                            "energy_balance_error")
    sphere_orientations: bool = Field(
        True, description="integrate the orientations of single spheres (their dynamics does "
        "not use them; snapshots and rotation analyses read them); false: a scene of spheres "
        "skips them (4 % of a sphere packing's step, P1) and its snapshots write NaN")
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
    from_stage: str | None = Field(
        None, min_length=1, description="the stages before this one run once, in OUT/shared, "
        "and every run starts from their end (a triaxial's specimen, prepared once for every "
        "confining pressure); the key must not change them")

    @field_validator("key")
    @classmethod
    def _key(cls, v):
        parts = v.split(".")
        if any(p == "" for p in parts):
            raise ValueError(f"sweep.key {v!r} has an empty part; write e.g. protocol.params.slope_angle")
        if parts[0] in ("sweep", "name"):
            raise ValueError(f"sweep.key cannot change {parts[0]!r}")
        return v


class ExecutorSpec(_Strict):
    """Where a batch runs (a sweep's runs, a calibration's): an executor plugin of the
    ``dem_core.executors`` group; ``--executor``/``--scheduler``/``--workers`` on the
    command line take precedence."""

    type: str = Field("processes", description="serial, processes, dask, or a third-party "
                                               "executor")
    scheduler: str | None = Field(None, description="dask: 'local', tcp://HOST:PORT or a "
                                                    "scheduler file (.json)")
    workers: int | None = Field(None, ge=1, le=1024, description="worker processes (default: "
                                                                "one per core)")

    @field_validator("type")
    @classmethod
    def _known(cls, v):
        known = registry.names("executor")
        if v not in known:
            raise ValueError(f"executor {v!r} is not installed; known: {', '.join(known)}")
        return v


class Scenario(_Strict):
    """A scene and the stages it runs through."""

    name: str = Field(..., pattern=NAME_PATTERN,
                      description="the run's name (its default folder runs/NAME): letters, "
                                  "digits and _ . + = -, at most 100 characters")
    description: str = ""
    groups: list[str] = Field(..., min_length=1, description="group names; ids in this order")
    time_step: float | Literal["auto"] = Field("auto", description="[s] or 'auto'")
    safety_factor: float = Field(0.25, gt=0, le=1)
    force_time_step: bool = False
    fuse_steps: bool = Field(False, description="run many steps per kernel call when the scene "
                                                "has nothing that acts between steps "
                                                "(dem_core.fused: 2-5x for scenes of a few "
                                                "clumps; compiled once per scene kind, ~20 s)")
    mass_scaling: MassScalingSpec | None = Field(None, description="heavier bodies where "
                                                 "they hold the time step down (quasi-static "
                                                 "runs)")
    gravity: Vector = Field((0.0, 0.0, 0.0), description="[m/s^2]")
    _g = field_validator("gravity")(lambda cls, v: _gravity(v))
    local_damping: float = Field(0.0, ge=0, lt=1, description="Cundall alpha [-]")
    threads: int = Field(1, ge=1)
    max_overlap_ratio: float = Field(0.5, gt=0, le=2, description="the monitor stops a run "
                                     "whose deepest overlap exceeds this fraction of the "
                                     "smaller radius (soft contacts, e.g. a rubber membrane's, "
                                     "may need more) [-]")
    skin: float | None = Field(None, gt=0, description="Verlet skin [m]")
    _skin = field_validator("skin")(lambda cls, v: v if v is None else _radius_scale(v, "skin"))
    particles: list[ParticleSpec] = Field(default_factory=list, description="may be empty "
                                          "when a boundary brings the particles (a strip)")
    boundaries: list[PluginSpec] = Field(default_factory=list)
    contacts: list[ContactSpec] = Field(..., min_length=1)
    stages: list[StageSpec] = Field(..., min_length=1)
    protocol: PluginSpec | None = None
    outputs: OutputSpec = Field(default_factory=OutputSpec)
    sweep: SweepSpec | None = Field(None, description="run the scene once per value of a key")
    executor: ExecutorSpec | None = Field(None, description="where a sweep's runs go")
    allow_no_contact: list[tuple[str, str]] = Field(
        default_factory=list,
        description="group pairs that may meet without a contact model (they pass through "
                    "each other); any other such pair is refused")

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
        scalings = [("mass_scaling", self.mass_scaling)] + [
            (f"stages.{k}.mass_scaling", st.mass_scaling) for k, st in enumerate(self.stages)]
        for where, ms in scalings:
            for name in (ms.groups or []) if ms is not None else []:
                if name not in known:
                    raise ValueError(f"{where}.groups: {name!r} is not declared; groups: "
                                     f"{', '.join(self.groups)}")
        n_boundaries = len(self.boundaries)
        removed: set[int] = set()
        for k, st in enumerate(self.stages):
            for n in st.contact_params:
                if not 0 <= n < len(self.contacts):
                    raise ValueError(f"stages.{k}.contact_params: there is no contacts.{n} "
                                     f"(the scenario has {len(self.contacts)} contact entries)")
            for n in st.walls:
                if not 0 <= n < n_boundaries + len(st.add_boundaries) or n in removed \
                        or n in st.remove_boundaries:
                    raise ValueError(f"stages.{k}.walls: boundary {n} does not exist at that "
                                     f"stage (0..{n_boundaries + len(st.add_boundaries) - 1}, "
                                     f"removed: {sorted(removed | set(st.remove_boundaries)) or 'none'})")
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
        for pair in self.allow_no_contact:
            for g in pair:
                if g not in known:
                    raise ValueError(f"allow_no_contact names group {g!r}, which is not "
                                     f"declared; groups: {', '.join(self.groups)}")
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
        elif e["type"] == "missing" and loc and isinstance(loc[-1], int):
            msg = "too few values here (a vector has 3 components, a quaternion 4)"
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
    bad = number_errors(Scenario, data, lines, source)
    if bad:
        raise ScenarioError("\n".join(bad))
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
    every = list(sc.boundaries) + [b for st in sc.stages for b in st.add_boundaries]
    for k, st in enumerate(sc.stages):
        for n, role in st.walls.items():
            specs.append((("stages", k, "walls", n), "role", PluginSpec(type=every[n].type,
                                                                         params=role)))
    for base, category, spec in specs:
        if category == "role":
            plugin = registry.load("boundary", spec.type)
            if getattr(plugin, "Role", None) is None:
                problems.append(f"{source}:{lines.get(base, '?')}: {'.'.join(map(str, base))}: "
                                f"boundary {base[3]} ({spec.type}) has no roles a stage could "
                                "change (only walls, rigid_wall, have)")
                continue
            model, prefix = plugin.Role, base
        else:
            model = None
        if model is None:
            try:
                plugin = registry.load(category, spec.type)
            except registry.PluginError as exc:
                line = lines.get(base + ("type",), lines.get(base, "?"))
                problems.append(f"{source}:{line}: {'.'.join(map(str, base + ('type',)))}: {exc}")
                continue
            model = plugin.Params
            prefix = base if base[0] == "stages" and base[2] == "contact_params" else base + ("params",)
        params = dict(spec.params)
        n_boundaries = len(sc.boundaries) if base[0] != "stages" else \
            len(sc.boundaries) + sum(len(st.add_boundaries) for st in sc.stages[:base[1] + 1])
        refs = _references(model, params, sc, base, n_boundaries)
        if refs:
            problems.extend(f"{source}:{lines.get(prefix + (key,), lines.get(base, '?'))}: "
                            f"{'.'.join(map(str, prefix + (key,)))}: {msg}" for key, msg in refs)
            continue
        numbers = number_errors(model, params, lines, source, prefix)
        if numbers:
            problems.extend(numbers)
            continue
        try:
            plugin_params[base] = model.model_validate(params)
        except ValidationError as err:
            # stage contact_params are merged into contacts.N: report them where they stand
            problems.append(format_errors(err, data, lines, source, model, prefix=prefix))
    if not problems:
        problems = _scene_problems(sc, plugin_params, lines, source)
    if problems:
        raise ScenarioError("\n".join(problems))
    return sc, plugin_params


def _references(model, params: dict, sc: Scenario, base: tuple, n_boundaries: int) -> list:
    """Check and convert (in ``params``) a plugin's references to groups and boundaries
    (fields typed :data:`dem_core.params.Group` / :data:`~dem_core.params.BoundaryRef`;
    ``group`` and ``*_group`` fields of a model that declares none are read as groups
    too).  Returns [(key, message)]."""
    from dem_core.params import reference_fields

    kinds = reference_fields(model)
    if not kinds:
        kinds = {k: "group" for k in params if k == "group" or str(k).endswith("_group")}
    out = []
    for key, kind in kinds.items():
        if key not in params or params[key] is None:
            continue
        v = params[key]
        if kind == "group":
            if isinstance(v, str) and not isinstance(v, bool):
                if v not in sc.groups:
                    out.append((key, f"group {v!r} is not declared; groups: {', '.join(sc.groups)}"))
                else:
                    params[key] = sc.groups.index(v)
            elif isinstance(v, int) and not isinstance(v, bool) and not 0 <= v < len(sc.groups):
                out.append((key, f"group {v} does not exist: the scenario declares "
                                 f"{len(sc.groups)} ({', '.join(sc.groups)}); give a name"))
        elif isinstance(v, bool):
            out.append((key, f"must be a boundary index (0..{n_boundaries - 1}), not the yes/no "
                             f"value {str(v).lower()}"))
        elif isinstance(v, int):
            if not 0 <= v < n_boundaries:
                out.append((key, f"there is no boundaries.{v} (the scenario has "
                                 f"{n_boundaries} boundary entries at that point)"))
            elif base[0] == "boundaries" and v == base[1]:
                out.append((key, f"boundaries.{v} cannot refer to itself"))
    return out


def _scene_problems(sc: Scenario, plugin_params: dict, lines: dict, source: str) -> list[str]:
    """What needs the scene as a whole: stage removals (only removable boundaries, none
    that a live boundary refers to), contacts entries that act on the same group pair, a
    bond law used as a contact law, and each plugin's own ``check_scene``."""
    from types import SimpleNamespace

    from dem_core.params import reference_fields

    out = []

    def say(key, msg):
        line = next((lines[key[:k]] for k in range(len(key), -1, -1) if key[:k] in lines), "?")
        out.append(f"{source}:{line}: {'.'.join(map(str, key)) or '(top level)'}: {msg}")

    entries = [(("boundaries", k), b) for k, b in enumerate(sc.boundaries)]
    for k, st in enumerate(sc.stages):
        entries += [(("stages", k, "add_boundaries", m), b) for m, b in enumerate(st.add_boundaries)]
    removed: dict[int, int] = {}
    added = len(sc.boundaries)
    for k, st in enumerate(sc.stages):
        for n in st.remove_boundaries:
            plugin = registry.load("boundary", entries[n][1].type)
            if not getattr(plugin, "removable", False):
                say(("stages", k, "remove_boundaries"),
                    f"boundaries entry {n} ({entries[n][1].type}) cannot be removed: only walls "
                    "(rigid_wall) can")
                continue
            for m, (key, b) in enumerate(entries[:added]):
                if m == n or m in removed:
                    continue
                bp = plugin_params.get(key)
                for field, kind in reference_fields(type(bp)).items() if bp is not None else ():
                    if kind == "boundary" and getattr(bp, field, None) == n:
                        say(("stages", k, "remove_boundaries"),
                            f"boundaries entry {n} is the {field} of {'.'.join(map(str, key))} "
                            f"({b.type}), which still acts: it cannot be removed")
            removed[n] = k
        added += len(st.add_boundaries)
    owner: dict[frozenset, int] = {}
    for k, c in enumerate(sc.contacts):
        plugin = registry.load("contact_model", c.type)
        if getattr(plugin, "role", "contact") == "bond":
            say(("contacts", k, "type"), f"{c.type!r} is a bond law (it holds bonded particles "
                                         "together, e.g. a membrane's), not a contact law; use a "
                                         "contact law such as linear_elastic")
        pairs = ([frozenset((a, b)) for a in sc.groups for b in sc.groups] if c.between == "all"
                 else [frozenset(p) for p in c.between])
        for pair in pairs:
            if pair in owner and owner[pair] != k:
                names = ", ".join(sorted(pair)) if len(pair) == 2 else f"{next(iter(pair))}, " \
                    f"{next(iter(pair))}"
                say(("contacts", k, "between"),
                    f"the group pair [{names}] already has a contact model (contacts."
                    f"{owner[pair]}): one model per pair (a stage's contact_params changes one)")
                break
            owner.setdefault(pair, k)
    scene = SimpleNamespace(scenario=sc, params=plugin_params,
                            boundaries=[(b.type, plugin_params.get(("boundaries", k)))
                                        for k, b in enumerate(sc.boundaries)])
    checks = [(("boundaries", k), "boundary", b) for k, b in enumerate(sc.boundaries)]
    if sc.protocol is not None:
        checks.append((("protocol",), "protocol", sc.protocol))
    for k, st in enumerate(sc.stages):
        for n in st.walls:
            key, plugin = ("stages", k, "walls", n), registry.load("boundary", entries[n][1].type)
            fn = getattr(plugin, "check_role", None)
            if fn is not None and key in plugin_params:
                for field, msg in fn(plugin_params[entries[n][0]], plugin_params[key], scene):
                    say(field if isinstance(field, tuple) else key + tuple(field.split(".")), msg)
    for key, category, spec in checks:
        fn = getattr(registry.load(category, spec.type), "check_scene", None)
        if fn is not None:
            for field, msg in fn(plugin_params[key], scene):
                # a field of the plugin's own params, or (a tuple) a key of the scenario
                say(field if isinstance(field, tuple) else key + (("params", field) if field else ()),
                    msg)
    return out


def check_file(path: str | Path, overrides: list[str] = ()) -> tuple[Scenario, dict]:
    """Load, override and validate a scenario file (nothing runs)."""
    from dem_core.scenario.loader import apply_overrides, load_file

    data, lines = load_file(path)
    apply_overrides(data, list(overrides))
    sc, params = validate(data, lines, str(path))
    check_inputs(sc, path, lines)
    return sc, params


def check_inputs(sc: Scenario, path: str | Path, lines: dict | None = None) -> None:
    """Read and check every file a scenario names (particle files row by row, clump
    templates whole), as ``--check`` does: nothing that a run would refuse later is
    left for it."""
    from dem_core.errors import InputError
    from dem_core.io.particles import read_particle_file
    from dem_core.shapes.clump import load_template

    lines = lines or {}
    base = Path(path).parent
    hint = ("paths are relative to the scenario file; make a template with: demrun clump MESH "
            "--distance 100 --ratio 0.2 --out DIR")

    def refuse(key, exc):
        line = lines.get(key, lines.get(key[:2], "?"))
        raise ScenarioError(f"{path}:{line}: {'.'.join(map(str, key))}: {exc}") from None

    def template(key, name):
        f = base / name
        if f.is_dir():
            refuse(key, f"{str(f)!r} is a folder; give a template file in it (*.clump.h5)")
        if not f.is_file():
            refuse(key, f"template file {str(f)!r} does not exist ({hint})")
        try:
            return load_template(f)
        except (InputError, OSError, ValueError) as exc:
            refuse(key, exc)

    for k, p in enumerate(sc.particles):
        if isinstance(p, FileParticles):
            try:
                read_particle_file(base / p.path, p.radius)
            except InputError as exc:
                refuse(("particles", k, "path"), exc)
        if isinstance(p, SingleClump):
            template(("particles", k, "template"), p.template)
        if isinstance(p, ClumpParticles):
            for m, name in enumerate(p.templates):
                template(("particles", k, "templates", m), name)
