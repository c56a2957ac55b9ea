"""The energy account of a running scene: where the work done on the particles went.

Switched on by ``Simulation(track_energy=True)``, :meth:`Simulation.account_energy` or a
scenario's ``outputs.energy: true`` (it costs a few flops per contact and body per step,
so it is off unless asked for).  From then on the kernels add, every step:

* the contact laws (those that declare ``accounts_energy``): the energy dissipated by
  friction (the slip's work, ``mu F_n`` times the slip increment) and by the dashpots,
  and the strain energy stored in the contacts (:func:`dem_core.kernels.pairs.count_energy`);
* the integrator: the work of gravity, of local damping and of the constraints (fixed,
  prescribed and wall-attached bodies), each force against the mean of the old and new
  half-step velocities, which makes their sum the exact change of the leapfrog's kinetic
  energy;
* moving walls: ``-(F_w . v_w + N_w rate_w) dt`` (:func:`dem_core.kernels.integrate.finish_step`);
* boundaries that apply forces (a membrane's pressure) report their work themselves
  (``work`` [J] of a handle given to :meth:`Simulation.add_energy_source`);
* bonds: their elastic energy now, from each bond law's ``elastic_energy``.

The balance closes the account: work done on the particles minus what they hold (kinetic
and strain energy, changes since the account started) minus what was dissipated.  It is
zero for the exact dynamics; its size measures the time integration's error, so it falls
with the time step (first order: the contact laws see the half-step velocities), and it
needs no reference run.  ``balance_error`` divides it by ``scale``, the energy that went
through the scene (the initial kinetic and strain energy plus the absolute work of every
source); a run's ``energy_balance_error`` result is the largest |balance| of its records
over their largest scale.
Not counted, so they appear in the balance: the energy a breaking bond releases, the
work of forces added by a plugin that does not report it (``complete`` is then false and
``missing`` names the plugin), and changes a protocol makes outside the dynamics:
particles added or removed, a wall set to a new position rather than moved by its
velocity (in the README's triaxial the two layers' compaction shows as two steps of
1e-4 of the energy through the run in the balance).
"""

from __future__ import annotations

import math

import numpy as np

from dem_core.kernels import integrate as ki

#: the account's terms as time series: name -> units (all [J] but the relative error)
TERMS = ("kinetic", "strain_contacts", "strain_bonds", "work_gravity", "work_walls",
         "work_constraints", "work_boundaries", "dissipated_friction", "dissipated_dashpot",
         "dissipated_damping", "balance", "scale", "balance_error")
UNITS = {name: ("1" if name == "balance_error" else "J") for name in TERMS}


def start(sim) -> None:
    """Open the account now: the kernels' energy columns, zero sums, and the reference
    bond energy (the kinetic and the contacts' strain energy are taken at the first step)."""
    sim.energy_account = np.zeros(ki.N_ACCOUNT)
    sim.energy_reference = np.array([bond_energy(sim)])
    for source in sim.energy_sources:
        source.work = 0.0


def bond_energy(sim) -> float:
    """Elastic energy of every bond set now [J] (NaN if a bond law cannot say)."""
    total = 0.0
    for bs in sim.interactions.bonds:
        fn = getattr(bs.model, "elastic_energy", None)
        if fn is None:
            return math.nan
        total += float(fn(bs.pairs, bs.hist, bs.row, sim.state.radius))
    return total


def missing(sim, bonds: float | None = None) -> list[str]:
    """What the account cannot see: contact laws that do not account energy, owners of
    force hooks that do not report their work, bond laws without ``elastic_energy``
    (``bonds``: :func:`bond_energy` if already computed)."""
    out = [f"contact law {b.model.name!r}" for b in sim.interactions.bindings
           if not getattr(b.model, "accounts_energy", False)]
    sources = {id(s) for s in sim.energy_sources}
    for when in ("pre_force", "post_force"):
        for h in sim.hooks[when]:
            owner = getattr(h, "__self__", h)
            if id(owner) not in sources:
                out.append(f"{when} hook {getattr(h, '__qualname__', repr(h))}")
    if math.isnan(bond_energy(sim) if bonds is None else bonds):
        out.append("a bond law without elastic_energy")
    return out


def terms(sim) -> dict[str, float]:
    """The account now (see :data:`TERMS`), plus ``complete`` (bool) and ``missing``
    (what it cannot see, see :func:`missing`).  Raises if the account is not open."""
    a = sim.energy_account
    if a.shape[0] == 0:
        raise RuntimeError("the energy account is not open: Simulation(track_energy=True), "
                           "sim.account_energy() or outputs.energy: true in a scenario")
    bonds0 = float(sim.energy_reference[0])
    started = bool(a[ki.E_STARTED])
    strain0 = float(a[ki.E_STRAIN0]) if started else 0.0
    ke0 = float(a[ki.E_KINETIC0]) if started else sim.state.kinetic_energy()
    t = dict(kinetic=float(a[ki.E_KINETIC]) if started else ke0, strain_contacts=float(a[ki.E_STRAIN]),
             strain_bonds=bond_energy(sim), work_gravity=float(a[ki.E_GRAVITY]),
             work_walls=float(a[ki.E_WALLS]), work_constraints=float(a[ki.E_CONSTRAINT]),
             work_boundaries=float(sum(s.work for s in sim.energy_sources)),
             dissipated_friction=float(a[ki.E_FRICTION]), dissipated_dashpot=float(a[ki.E_DASHPOT]),
             dissipated_damping=float(a[ki.E_DAMPING]))
    works = (t["work_gravity"], t["work_walls"], t["work_constraints"], t["work_boundaries"])
    held = (t["kinetic"] - ke0) + (t["strain_contacts"] - strain0) + (
        (t["strain_bonds"] - bonds0) if sim.interactions.bonds else 0.0)
    lost = t["dissipated_friction"] + t["dissipated_dashpot"] + t["dissipated_damping"]
    t["balance"] = sum(works) - held - lost
    scale = ke0 + strain0 + (bonds0 if sim.interactions.bonds else 0.0) + sum(abs(w) for w in works)
    t["scale"] = scale
    t["balance_error"] = t["balance"] / scale if scale > 0.0 else 0.0
    gaps = missing(sim, t["strain_bonds"])
    t["complete"], t["missing"] = not gaps, gaps
    return t


def run_error(balance, scale) -> float:
    """A run's balance error [-]: the largest |balance| of its records over their largest
    scale (NaN when no record has a scale)."""
    b, s = np.abs(np.asarray(balance, float)), np.asarray(scale, float)
    ok = np.isfinite(b) & np.isfinite(s)
    if not ok.any() or np.max(s[ok]) <= 0.0:
        return math.nan
    return float(np.max(b[ok]) / np.max(s[ok]))
