"""The ``membrane`` boundary (issue 5, items 2 and 4): bonded lattice in a scene, confining
pressure from the deformed triangles, volume, end rings fixed, refusals before a run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_core import SceneBuilder, Simulation, registry
from dem_core.contract import SetupContext
from dem_plugins.boundary import membrane as mb
from dem_plugins.boundary.membrane_lattice import lattice_modulus

KN, KT = 3.4e8, 2.4e8  # Table 1 [Pa/m]
T = 0.0025  # thickness [m]


def _empty_membrane(pressure, radius=0.015, height=0.09, threads=1, local_damping=0.7, **kw):
    p = mb.Params(radius=radius, height=height, thickness=T, confining_pressure=pressure, **kw)
    blk = mb.particles(p)
    b = SceneBuilder()
    b.add_spheres(blk["position"], blk["radius"], density=blk["density"])
    sim = Simulation(b.build(), local_damping=local_damping, threads=threads)
    sim.add_contact_model("linear_elastic", dict(effective_modulus=1.06e6, stiffness_ratio=1.46,
                                                 friction_coefficient=0.5))
    h = mb.setup(sim, p, SetupContext(range(0, len(blk["position"])), ()))
    return sim, h, p


def test_two_threads_give_the_one_thread_answer():
    """The pressure on several threads (interior triangles race-free, borders serial) and
    the bonds on per-thread buffers: an inflating membrane after 500 steps sits where the
    one-thread run puts it, to round-off (summation order only: 2e-16 m for displacements
    of 3e-5 m).  Undamped: local damping's sign(F) jumps where the forces are at round-off
    level, as they are at the start, which made the runs differ by 2e-8 m."""
    from dem_core.config import set_threads

    runs = []
    for threads in (1, 2):
        sim, h, _ = _empty_membrane(-400.0, threads=threads, local_damping=0.0)
        start = sim.state.position.copy()
        sim.step(500)
        runs.append(sim.state.position.copy())
        assert (h._split is not None) == (threads > 1)
    set_threads(1)
    moved = np.abs(runs[0] - start).max()
    assert moved > 1e-5
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-9 * moved)


def test_registered_and_density_conserves_mass_per_area():
    plugin = registry.load("boundary", "membrane")
    assert plugin.setup is mb.setup
    p = mb.Params(radius=0.15, height=0.3)
    blk = mb.particles(p)
    lat = mb._lattice(p)
    cell = math.sqrt(3) / 2 * lat.spacing_circumferential * lat.spacing_axial / (
        math.sqrt(3) / 2 * lat.spacing_circumferential)  # ring spacing x circumferential
    # one particle per lattice cell carries the rubber of that cell
    m_p = blk["density"] * math.pi * T**3 / 6
    rubber_per_cell = 941.0 * T * lat.spacing_circumferential * lat.spacing_axial
    assert m_p == pytest.approx(rubber_per_cell, rel=2e-3)
    assert cell > 0


def test_inflated_empty_membrane_follows_the_hoop_strain():
    """A long empty membrane, ends fixed, inflated by a small internal pressure p: at mid
    height the hoop strain is (1 - nu^2) p R / E_2D (ends held: no axial strain), with
    E_2D and nu of the lattice theory; tolerance 2 % (end zones and the lattice's
    polygonal radius)."""
    p_in = 400.0  # [Pa]; hoop strain ~0.25 %
    sim, h, prm = _empty_membrane(-p_in)
    r0 = h.mid_height_radius()
    sim.run(200_000, until=lambda s: s.unbalanced_force_ratio < 1e-6, check_every=500)
    assert sim.unbalanced_force_ratio < 1e-6
    e2d, nu = lattice_modulus(KN, KT, 0.5 * T)
    expect = (1 - nu**2) * p_in * r0 / e2d
    strain = h.mid_height_radius() / r0 - 1.0
    assert 0 < strain < 0.01
    assert strain == pytest.approx(expect, rel=0.02)


def test_volume_and_area_of_the_undeformed_membrane():
    sim, h, p = _empty_membrane(0.0, radius=0.05, height=0.1)
    # Eq. 18 closed by the plates, corrected to the inner face: pi R^2 h within 0.1 %
    assert h.volume() == pytest.approx(math.pi * 0.05**2 * 0.1, rel=1e-3)
    assert h.series(sim)["specimen_volume"][1] == "m^3"


def test_pressure_forces_point_inwards_and_sum_to_the_lateral_load():
    sim, h, p = _empty_membrane(1000.0, radius=0.03, height=0.06)
    sim.prepare()
    buf = np.zeros((h.n, 3))
    from dem_plugins.boundary.membrane_lattice import pressure_forces

    pressure_forces(sim.state.position[h.sl], h.triangles, 1000.0, buf)
    x = sim.state.position[h.sl]
    radial = np.einsum("ij,ij->i", buf[:, :2], x[:, :2]) / np.linalg.norm(x[:, :2], axis=1)
    assert np.all(radial[np.isin(np.arange(h.n), np.r_[h.lattice.bottom, h.lattice.top], invert=True)] < 0)
    m = h.measures()
    # total inward force = sigma x centre-surface lateral area (to the polygon's error)
    assert -radial.sum() == pytest.approx(1000.0 * m.area_centre, rel=2e-3)


@pytest.mark.parametrize("kw, words", [
    (dict(spacing_factor=0.85), "holes open"),
    (dict(spacing_factor=0.8, expected_stretch=0.2), "0.866"),
])
def test_geometries_that_let_particles_through_are_refused(kw, words):
    with pytest.raises(ValueError, match=words):
        mb.Params(radius=0.1, height=0.2, **kw)


def test_membrane_particles_coarser_than_the_specimen_are_refused():
    p = mb.Params(radius=0.03, height=0.05, thickness=T, spacing_factor=0.78,
                  expected_stretch=0.1)
    blk = mb.particles(p)
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0.025]], 0.0002, density=2700.0)  # a 0.4 mm grain
    b.add_spheres(blk["position"], blk["radius"], density=blk["density"])
    sim = Simulation(b.build())
    sim.add_contact_model("linear_elastic", dict(effective_modulus=1e6, stiffness_ratio=1.46,
                                                 friction_coefficient=0.5))
    with pytest.raises(ValueError, match="coarser than the smallest specimen particle"):
        mb.setup(sim, p, SetupContext(range(1, 1 + len(blk["position"])), ()))


def test_bond_forces_come_with_the_contact_forces():
    """Snapshots and micro analysis get the bond forces: on an inflated membrane at rest
    the bond forces on each particle balance its pressure load."""
    sim, h, p = _empty_membrane(-400.0)
    sim.run(200_000, until=lambda s: s.unbalanced_force_ratio < 1e-7, check_every=500)
    c = sim.contact_forces()
    bp, bf = c["bond_pairs"], c["bond_force"]
    assert len(bp) == len(h.lattice.bonds)
    net = np.zeros((h.n, 3))
    np.add.at(net, bp[:, 0], bf)
    np.add.at(net, bp[:, 1], -bf)
    from dem_plugins.boundary.membrane_lattice import pressure_forces

    load = np.zeros((h.n, 3))
    pressure_forces(sim.state.position[h.sl], h.triangles, h.applied_pressure, load)
    free = np.setdiff1d(np.arange(h.n), np.r_[h.lattice.bottom, h.lattice.top])
    resid = np.linalg.norm(net[free] + load[free], axis=1)
    assert np.max(resid) < 1e-3 * np.mean(np.linalg.norm(load[free], axis=1))


@pytest.mark.parametrize("end_group, k_expected", [(None, 2.0e3), (2, 2.0e6)])
def test_a_clast_on_an_end_ring_meets_the_end_group_law(end_group, k_expected):
    """The end rings' particles take ``end_group``: a clast pressed on a top-ring particle
    (its weight, 0.1 N) sits at the overlap F / k_n of the law between the clast's group and
    the ring's -- the plates' stiff law (2e6 N/m) with end_group, the soft membrane law (2e3
    N/m) without -- to 1e-6 of the overlap; the rest of the membrane keeps its group."""
    p = mb.Params(radius=0.0125, height=0.008, thickness=T, end_group=end_group)
    blk = mb.particles(p)
    lat = mb._lattice(p)
    ring = np.concatenate([lat.bottom, lat.top])
    rest = np.setdiff1d(np.arange(lat.n_particles), ring)
    assert np.all(blk["group"][rest] == 0)
    assert np.all(blk["group"][ring] == (0 if end_group is None else end_group))
    top = lat.top[0]
    r_c = 0.004
    mass, g = 0.1 / 9.81, 9.81
    above = blk["position"][top] + [0.0, 0.0, 0.5 * T + r_c]
    b = SceneBuilder()
    b.add_spheres(blk["position"], blk["radius"], density=blk["density"], group=blk["group"])
    b.add_spheres([above], r_c, mass=[mass], group=1, fixed_dof=0b111011)  # z free only
    sim = Simulation(b.build(), gravity=(0.0, 0.0, -g), local_damping=0.7)
    soft = dict(normal_stiffness=2.0e3, shear_stiffness=1.4e3, friction_coefficient=0.5)
    stiff = dict(normal_stiffness=2.0e6, shear_stiffness=1.4e6, friction_coefficient=0.5)
    sim.add_contact_model("linear_elastic", soft, between=[(0, 0), (0, 1), (0, 2), (2, 2)])
    sim.add_contact_model("linear_elastic", stiff, between=[(1, 2), (1, 1)])
    mb.setup(sim, p, SetupContext(range(0, lat.n_particles), ()))
    sim.step(40000)
    c = lat.n_particles
    gap = np.linalg.norm(sim.state.position[c] - sim.state.position[top])
    overlap = 0.5 * T + r_c - gap
    assert overlap == pytest.approx(mass * g / k_expected, rel=1e-6)
