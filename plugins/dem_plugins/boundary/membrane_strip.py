"""Boundary ``membrane_strip``: a flat strip of the bonded-particle membrane for the
calibration tests (the paper's tensile test, section 4.2: 75.0 x 22.0 x 2.5 mm), in the
plane z = ``origin[2]``, long along x.  Same lattice, density rule and ``parallel_bond``
bonds as the cylindrical ``membrane``.  The first and last ``clamp_rows`` rows are
clamped kinematically (all degrees of freedom prescribed: the limit of the paper's 1e5 x
stiffer clamp bonds, without shrinking the time step); :meth:`Strip.set_pull_velocity`
moves the far clamp along x.  ``clamp: none`` leaves the whole strip free (a piece of
membrane in the sliding test).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.contract import BoundaryHandleBase, SetupContext
from dem_core.params import Group
from dem_plugins.boundary import membrane_lattice as ml


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    length: float = Field(0.075, gt=0, description="strip length along x [m]")
    width: float = Field(0.022, gt=0, description="strip width along y [m]")
    thickness: float = Field(0.0025, gt=0, description="thickness = particle diameter [m]")
    origin: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="first row [m]")
    spacing_factor: float = Field(0.72, gt=0, le=0.866, description="centre spacing / t [-]")
    rubber_density: float = Field(941.0, gt=0, description="[kg/m^3]")
    normal_stiffness: float = Field(3.4e8, gt=0, description="bond k_n bar [Pa/m]")
    shear_stiffness: float = Field(2.4e8, ge=0, description="bond k_t bar [Pa/m]")
    sheet_thickness: float | None = Field(
        None, gt=0, description="the rubber sheet's thickness [m] when the particles are "
        "coarser (a cheaper membrane): the bond stiffnesses, given for particles of this "
        "diameter, scaled by (sheet_thickness/thickness)^2 and the particles' density so "
        "that the sheet's tension per strain (E_2D) and mass per area stay its own")
    group: Group = Field(0, description="material group of the strip's particles (its name)")
    clamp_rows: int = Field(1, ge=1, description="rows clamped at each end")
    clamp: str = Field("both", pattern="^(both|near|none)$",
                       description="'both' ends (tensile), the 'near' end only (suspension) "
                                   "or 'none' (a free piece, as in the sliding test)")

    @model_validator(mode="after")
    def _size(self):
        for name in ("length", "width", "thickness"):
            if getattr(self, name) > 5.0:
                raise ValueError(f"{name} = {getattr(self, name):g} m is more than 5 m: lengths "
                                 "are in metres (millimetres divided by 1000?)")
        from dem_core.limits import check_particle_count

        s = self.spacing_factor * self.thickness
        check_particle_count((self.length / (s * math.sqrt(3.0) / 2.0)) * (self.width / s),
                             "the strip lattice")
        rows, per_row = self.rows(), int(round(self.width / s))
        if per_row < 2:
            raise ValueError(f"width {self.width:g} m holds {per_row} particle(s) across at a "
                             f"spacing of {s:.3g} m: a strip needs 2 or more")
        if rows < 3:
            raise ValueError(f"length {self.length:g} m holds {rows} row(s) at a row spacing of "
                             f"{s * math.sqrt(3.0) / 2.0:.3g} m: a strip needs 3 or more")
        clamped = {"both": 2, "near": 1, "none": 0}[self.clamp] * self.clamp_rows
        if clamped >= rows:
            raise ValueError(f"clamp_rows {self.clamp_rows} clamps {clamped} of the strip's "
                             f"{rows} rows ({self.clamp}): no row is left free")
        return self

    def rows(self) -> int:
        """Rows of the lattice along the length (as membrane_lattice.flat_lattice makes it)."""
        dz = self.spacing_factor * self.thickness * math.sqrt(3.0) / 2.0
        return max(1, int(round(self.length / dz))) + 1


class Strip(BoundaryHandleBase):
    def __init__(self, sim, params: Params, first: int, lat: ml.MembraneLattice):
        self.sim, self.params, self.first, self.lattice = sim, params, first, lat
        rows = lat.ring
        K = int(rows.max()) + 1
        c = params.clamp_rows
        self.near = np.flatnonzero(rows < c) + first if params.clamp != "none" \
            else np.zeros(0, dtype=np.int64)
        self.far = np.flatnonzero(rows >= K - c) + first if params.clamp == "both" \
            else np.zeros(0, dtype=np.int64)
        #: gauge length between the innermost clamped rows [m]
        self.gauge_length = float((K - 1 - 2 * (c - 1)) * lat.spacing_axial)
        self.n_per_row = lat.per_ring

    def set_pull_velocity(self, v: float) -> None:
        """Velocity of the far clamp along x [m/s] (the near clamp stays fixed)."""
        st = self.sim.state
        st.prescribed_velocity[st.body[self.far]] = (v, 0.0, 0.0)
        st.refresh_particles()

    def elongation(self) -> float:
        """Mean x displacement of the far clamp relative to the near one, less the
        initial gauge [m]."""
        x = self.sim.state.position
        return float(x[self.far, 0].mean() - x[self.near, 0].mean()
                     - (self.lattice.position[self.far - self.first, 0].mean()
                        - self.lattice.position[self.near - self.first, 0].mean()))

    def reaction(self) -> float:
        """x force the strip exerts on the far clamp [N] (from the bond forces: tension
        pulls the clamp back, reported positive)."""
        c = self.sim.contact_forces()
        bp, bf = c["bond_pairs"], c["bond_force"]
        far = np.zeros(self.sim.state.n_particles, dtype=bool)
        far[self.far] = True
        fi, fj = far[bp[:, 0]], far[bp[:, 1]]
        # force on i is bf, on j is -bf; only bonds crossing into the clamp count
        total = bf[fi & ~fj, 0].sum() - bf[fj & ~fi, 0].sum()
        return float(-total)


def _lattice(p: Params) -> ml.MembraneLattice:
    return ml.flat_lattice(p.length, p.width, p.thickness, spacing_factor=p.spacing_factor,
                           origin=p.origin)


def particles(params: Params) -> dict:
    lat = _lattice(params)
    rho = ml.particle_density(params.rubber_density, lat.spacing_circumferential,
                              params.thickness, params.sheet_thickness)
    return {"position": lat.position, "radius": lat.particle_radius, "density": rho,
            "group": params.group}


def setup(sim, params: Params, context: SetupContext) -> Strip:
    from dem_core.state import DOF_ALL

    particles = context.particles
    lat = _lattice(params)
    if particles is None:
        blk = globals()["particles"](params)
        particles = sim.add_spheres(blk["position"], blk["radius"], density=blk["density"],
                                    group=blk["group"])
    first = particles.start
    kn, kt = ml.sheet_bonds(params.normal_stiffness, params.shear_stiffness,
                            params.thickness, params.sheet_thickness)
    sim.add_bonds("parallel_bond", dict(normal_stiffness=kn, shear_stiffness=kt),
                  lat.bonds.astype(np.int64) + first)
    strip = Strip(sim, params, first, lat)
    st = sim.state
    clamped = np.r_[strip.near, strip.far].astype(np.int64)
    if len(clamped):
        st.set_fixed(st.body[clamped], dof=DOF_ALL, velocity=(0.0, 0.0, 0.0))
    return strip


class MembraneStrip:
    """Plugin object registered as ``membrane_strip`` (group ``dem_core.boundaries``)."""

    name = "membrane_strip"
    example = "dem_core.examples:tensile.yaml"  # the contract test's tiny scene
    Params = Params
    setup = staticmethod(setup)
    particles = staticmethod(particles)
