"""Boundary plugin ``rigid_wall``: planes, finite plates (disks) and cylinders.

Each wall moves with a prescribed velocity or under servo control to a target stress.
The resultant force of the particles on the wall is measured every step
(``Simulation.wall_force[w]`` [N]; ``wall_normal_force[w]``: sum of the contact normal
forces [N]).

Servo (PFC style).  The wall velocity along its inward normal is updated every step::

    v = G (sigma_target - sigma),    G = relaxation * A / (k_sum dt)

with ``sigma = sum of normal contact forces / A`` [Pa], ``A`` the loaded area (a disk: pi
R^2; a cylinder: 2 pi R h of its contact height; a plane: ``area`` given), and ``k_sum`` the
sum of the normal stiffnesses of the wall's contacts [N/m]: with ``relaxation = 1`` one
step would remove the whole stress error if the packing behaved like those springs.
``relaxation`` < 1 keeps it stable (0.5 by default), ``max_speed`` [m/s] caps the wall
speed, and with no contacts the wall advances at ``max_speed``.  A cylinder's radius
changes instead (``radius_rate = -v``).  Converged: ``|sigma - sigma_target| <= tolerance *
sigma_target`` (``ServoWall.converged``), and the protocol decides how many consecutive
checks it wants.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.contract import BoundaryHandleBase, SetupContext
from dem_core.params import Group


class Servo(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    target_stress: float = Field(..., gt=0, description="target normal stress [Pa] (compression)")
    relaxation: float = Field(0.5, gt=0, le=1, description="servo gain factor [-]")
    max_speed: float = Field(..., gt=0, description="largest wall speed [m/s]")
    tolerance: float = Field(1e-3, gt=0, description="relative stress tolerance for convergence")
    area: float | None = Field(None, gt=0, description="loaded area [m^2] (needed for a plane)")


class Params(BaseModel):
    """One rigid wall."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    shape: Literal["plane", "disk", "cylinder"]
    point: tuple[float, float, float] = Field(..., description="a point on the wall / its centre [m]")
    normal: tuple[float, float, float] = Field(
        ..., description="unit normal into the specimen (plane, disk) or axis (cylinder)")
    radius: float | None = Field(None, gt=0, description="disk or cylinder radius [m]")
    half_length: float | None = Field(None, gt=0, description="cylinder half length [m]")
    outside: bool = Field(False, description="cylinder only: a solid core with the "
                                             "particles outside it (e.g. inside a membrane)")
    group: Group = Field(0, description="material group of the wall (its name)")
    velocity: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="[m/s]")
    servo: Servo | None = None

    @model_validator(mode="after")
    def _shape_fields(self):
        from dem_core.limits import COORDINATE_LIMIT, SPEED_LIMIT

        far = max(abs(x) for x in self.point)
        size = max(self.radius or 0.0, self.half_length or 0.0)
        if far > COORDINATE_LIMIT or size > COORDINATE_LIMIT:
            raise ValueError(f"the wall is {max(far, size):g} m from the origin or across, more "
                             f"than {COORDINATE_LIMIT:g} m: lengths are in metres (millimetres "
                             "divided by 1000?)")
        speed = math.sqrt(sum(v * v for v in self.velocity))
        if speed > SPEED_LIMIT or (self.servo is not None and self.servo.max_speed > SPEED_LIMIT):
            raise ValueError(f"a wall speed of {max(speed, self.servo.max_speed if self.servo else 0):g}"
                             f" m/s, more than {SPEED_LIMIT:g} m/s: velocities are in m/s")
        if self.shape in ("disk", "cylinder") and self.radius is None:
            raise ValueError(f"a {self.shape} wall needs 'radius' [m]")
        if self.shape == "plane" and self.radius is not None:
            raise ValueError("'radius' is for disks and cylinders: a plane is unbounded")
        if self.shape != "cylinder" and self.half_length is not None:
            raise ValueError(f"'half_length' is for cylinders, not a {self.shape}")
        if self.shape == "plane" and self.servo is not None and self.servo.area is None:
            raise ValueError("a servo-controlled plane needs 'servo.area' [m^2]")
        area = self.servo.area if self.servo is not None else None
        if self.shape == "cylinder" and area is not None:
            raise ValueError("'servo.area' is for plates: a cylinder's loaded area follows from "
                             "its radius and contact height")
        if self.shape == "disk" and area is not None and area > math.pi * self.radius**2 * (1 + 1e-9):
            raise ValueError(f"servo.area {area:g} m^2 is larger than the disk itself "
                             f"(pi R^2 = {math.pi * self.radius**2:.4g} m^2): give the loaded "
                             "area (the specimen's cross-section) in m^2")
        big = max(abs(x) for x in self.normal)
        if big == 0.0 or math.sqrt(sum((x / big) ** 2 for x in self.normal)) * big < 1e-9:
            raise ValueError(f"'normal' {list(self.normal)} must be a non-zero vector (a "
                             "direction; it is normalised)")
        if self.outside and self.shape != "cylinder":
            raise ValueError("'outside' is for cylinder walls (a solid core)")
        if self.outside and self.servo is not None:
            raise ValueError("a solid core (outside: true) cannot be servo-controlled; "
                             "servo the plates or the container cylinder instead")
        return self


class ServoWall(BoundaryHandleBase):
    """Handle returned by :func:`setup`: the wall index, stress measure and servo state
    (a :class:`dem_core.contract.ServoBoundary`)."""

    def __init__(self, sim, index: int, params: Params):
        self.sim = sim
        self.index = index
        self.params = params
        self.servo = params.servo
        self.sigma = 0.0
        self._height = (0.0, -1)  # (contact height [m], neighbour build it was taken at)

    def area(self) -> float:
        sim, w, p = self.sim, self.index, self.params
        if p.servo is not None and p.servo.area is not None:
            return p.servo.area
        if p.shape == "disk":
            return math.pi * sim.wall_extent[w] ** 2
        if p.shape == "cylinder":
            h = 2.0 * p.half_length if p.half_length else self._contact_height()
            return 2.0 * math.pi * sim.wall_radius[w] * h
        raise ValueError("plane wall: give an area to measure stress")

    def _contact_height(self) -> float:
        """Axial extent of the particles near the cylinder [m], taken once per neighbour
        build (not every step)."""
        sim, w = self.sim, self.index
        if self._height[1] == sim.n_rebuilds:
            return self._height[0]
        walls, parts, _ = sim.wall_pairs()
        sel = parts[walls == w]
        if len(sel) == 0:
            h = 1.0
        else:
            z = sim.state.position[sel] @ sim.wall_axis[w]
            h = max(float(z.max() - z.min()), float(2 * sim.state.radius[sel].max()))
        self._height = (h, sim.n_rebuilds)
        return h

    def state(self) -> dict:
        """What a checkpoint keeps (the last stress and the cached contact height)."""
        return {"sigma": self.sigma, "height": list(self._height)}

    def restore(self, d: dict) -> None:
        self.sigma = float(d["sigma"])
        self._height = (float(d["height"][0]), int(d["height"][1]))

    def stress(self) -> float:
        """Normal stress on the wall [Pa] (compression positive)."""
        return float(self.sim.wall_normal_force[self.index]) / self.area()

    @property
    def converged(self) -> bool:
        s = self.servo
        return s is not None and abs(self.sigma - s.target_stress) <= s.tolerance * s.target_stress

    def update(self, sim) -> None:
        """post_integrate hook: new wall velocity from the stress error."""
        s = self.servo
        w = self.index
        area = self.area()
        self.sigma = float(sim.wall_normal_force[w]) / area
        k = float(sim.wall_stiffness[w])
        f = sim.wall_force[w]
        if k == 0.0 and (f[0] != 0.0 or f[1] != 0.0 or f[2] != 0.0):  # no array per step
            raise ValueError(
                f"servo wall {w}: it carries {float(np.linalg.norm(sim.wall_force[w])):.4g} N but its "
                "contacts report no stiffness (a contact law whose wall kernel does not fill "
                "out.wall_stiffness): the servo has no gain; use a law that provides it "
                "(provides_wall_stiffness, dem_core.contract)")
        err = s.target_stress - self.sigma
        if k > 0.0:
            v = s.relaxation * area * err / (k * sim.dt)
        else:
            v = s.max_speed if err > 0 else 0.0
        v = max(-s.max_speed, min(s.max_speed, v))
        if self.params.shape == "cylinder":
            sim.wall_radius_rate[w] = -v
        else:
            sim.wall_velocity[w] = v * sim.wall_axis[w]


def setup(sim, params: Params, context: SetupContext | None = None) -> ServoWall:
    """Add the wall to ``sim`` (and its servo hook); returns its :class:`ServoWall`."""
    p = params
    n = np.asarray(p.normal, dtype=float)
    if p.shape == "plane":
        w = sim.add_wall("plane", p.point, n, group=p.group, velocity=p.velocity)
    elif p.shape == "disk":
        w = sim.add_wall("disk", p.point, n, extent=p.radius, group=p.group, velocity=p.velocity)
    else:
        w = sim.add_wall("cylinder", p.point, n, radius=p.radius,
                         extent=p.half_length if p.half_length else math.inf,
                         group=p.group, velocity=p.velocity, outside=p.outside)
    handle = ServoWall(sim, w, p)
    if p.servo is not None:
        sim.add_hook("post_integrate", handle.update)
    return handle


def check_scene(params: Params, scene) -> list[tuple[str, str]]:
    """A servo wall needs the contact stiffness of the laws that touch it."""
    from dem_core import registry

    if params.servo is None:
        return []
    sc = scene.scenario
    group = sc.groups[params.group] if isinstance(params.group, int) else params.group
    out = []
    for k, c in enumerate(sc.contacts):
        touches = c.between == "all" or any(group in pair for pair in c.between)
        law = registry.load("contact_model", c.type)
        if touches and law.wall_kernel is not None and not getattr(law, "provides_wall_stiffness",
                                                                   False):
            out.append((("contacts", k, "type"),
                        f"contact law {c.type!r} does not report its wall-contact stiffness "
                        "(provides_wall_stiffness), which the servo wall in group "
                        f"{group!r} needs for its gain; use a law that provides it"))
    return out


class RigidWall:
    """Plugin object registered as ``rigid_wall`` (group ``dem_core.boundaries``)."""

    name = "rigid_wall"
    example = "dem_core.examples:gravity_deposition.yaml"  # the contract test's tiny scene
    removable = True  # a stage may remove it (remove_boundaries)
    Params = Params
    setup = staticmethod(setup)
    check_scene = staticmethod(check_scene)
