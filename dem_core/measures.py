"""Measures of a :class:`dem_core.Simulation`: the read-only ones of every step
(:class:`SceneMeasures`, which the simulation inherits) and those that allocate (for
snapshots and the micro analysis, not for every step)."""

from __future__ import annotations

import math

import numpy as np

from dem_core.kernels import integrate as ki
from dem_core.kernels.walls import wall_normals


class SceneMeasures:
    """What a running :class:`dem_core.Simulation` reports of its last step and tables
    (a base class of it: these read ``summary``, ``contacts`` and ``state``)."""

    @property
    def unbalanced_force_ratio(self) -> float:
        """Mean |net force| on free bodies / mean |contact force| [-] (inf: no contact force)."""
        s = self.summary
        if s[ki.S_N_FREE] == 0 or s[ki.S_ACTIVE] == 0 or s[ki.S_FORCE_SUM] == 0.0:
            return math.inf if s[ki.S_N_FREE] else 0.0
        return (s[ki.S_UNBALANCED_SUM] / s[ki.S_N_FREE]) / (s[ki.S_FORCE_SUM] / s[ki.S_ACTIVE])

    @property
    def n_contacts(self) -> int:
        """Force-carrying contacts in the last step (particle and wall)."""
        return int(self.summary[ki.S_ACTIVE])

    n_pairs = property(lambda self: self.contacts.n_pairs if self.prepared else 0,
                       doc="Particle pairs in the neighbour list.")
    n_wall_pairs = property(lambda self: self.contacts.n_wall_pairs if self.prepared else 0,
                            doc="Particle-wall pairs in the neighbour list.")
    n_rebuilds = property(lambda self: self.contacts.n_rebuilds if self.prepared else 0,
                          doc="Neighbour builds so far.")

    def particle_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pair_i, pair_j, history) of the current pair table (views)."""
        return self.contacts.particle_pairs()

    def wall_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(wall, particle, history) of the current wall-pair table (views)."""
        return self.contacts.particle_wall_pairs()

    def contact_forces(self) -> dict[str, np.ndarray]:
        """Every force-carrying contact now, with its point, normal and force (see
        :func:`contact_forces`)."""
        return contact_forces(self)

    def energy(self) -> dict:
        """The energy account now: each term [J], the balance and its relative error (see
        :func:`dem_core.energy.terms`)."""
        from dem_core.energy import terms

        return terms(self)

    def memory_bytes(self) -> dict[str, int]:
        """Bytes held by state, contact tables, broad phase and force buffers."""
        tabs, bp = self.contacts.nbytes()
        return dict(state=self.state.nbytes(), contacts=tabs, broad_phase=bp,
                    forces=self.force_buf.nbytes + self.torque_buf.nbytes)


def forces_from_outside(pairs, force, nodes, n_particles: int) -> np.ndarray:
    """(len(nodes), 3) [N]: on each particle of ``nodes`` (distinct indices), the sum of
    the pair forces that particles outside ``nodes`` exert on it (``pairs`` (m, 2),
    ``force`` (m, 3) the force on the pair's first particle, the second gets the opposite,
    as :func:`contact_forces` gives them)."""
    where = np.full(int(n_particles), -1, dtype=np.int64)
    where[nodes] = np.arange(len(nodes))
    ij = np.asarray(pairs).reshape(-1, 2)
    fc = np.asarray(force).reshape(-1, 3)
    a, b = where[ij[:, 0]], where[ij[:, 1]]
    out = np.zeros((len(nodes), 3))
    ia, ib = (a >= 0) & (b < 0), (b >= 0) & (a < 0)
    np.add.at(out, a[ia], fc[ia])
    np.add.at(out, b[ib], -fc[ib])
    return out


def contact_forces(sim) -> dict[str, np.ndarray]:
    """Every force-carrying contact now (for snapshots and micro analysis; allocates,
    so not for every step).  Keys: ``contact_pairs`` (n, 2) particle indices i < j,
    ``contact_point`` [m], ``contact_normal`` (unit, i to j), ``contact_force`` [N]
    (on i; j gets the opposite), and ``wall_contact_pairs`` (wall, particle),
    ``wall_contact_point``, ``wall_contact_normal`` (particle to wall),
    ``wall_contact_force`` (on the particle); ``bond_pairs`` and ``bond_force`` (on i)
    of every bond set whose model has ``pair_forces``.  Each contact model supplies the force
    through its optional ``pair_forces``/``wall_forces`` kernels; a model without them
    raises ``NotImplementedError``."""
    if not sim.prepared:
        sim.prepare()
    st = sim.state
    pv = sim.particle_view
    i, j, _ = sim.particle_pairs()
    f = np.zeros((len(i), 3))
    ww, wp, _ = sim.wall_pairs()
    fw = np.zeros((len(wp), 3))
    for b in sim.interactions.bindings:
        if getattr(b.model, "pair_forces", None) is None:
            raise NotImplementedError(f"contact model {b.model.name!r} offers no "
                                      "'pair_forces' kernel")
        if len(i):
            b.model.pair_forces(sim.pair_view, pv, b.table, sim.model_of, b.model_id, f)
        wf = getattr(b.model, "wall_forces", None)
        if len(wp) and wf is not None:
            wf(sim.wall_pair_view, pv, sim.wall_view, b.table, sim.model_of,
               b.model_id, fw)
    on = np.flatnonzero(np.any(f != 0.0, axis=1))
    i, j, f = i[on], j[on], f[on]
    d = st.position[j] - st.position[i]
    dist = np.linalg.norm(d, axis=1)
    n = d / dist[:, None]
    ov = st.radius[i] + st.radius[j] - dist
    point = st.position[i] + (st.radius[i] - 0.5 * ov)[:, None] * n
    on = np.flatnonzero(np.any(fw != 0.0, axis=1))
    ww, wp, fw = ww[on], wp[on], fw[on]
    gaps, nw = wall_normals(ww, wp, sim.wall_kind, sim.wall_point, sim.wall_axis,
                            sim.wall_radius, sim.wall_extent, st.position, st.radius)
    wpoint = st.position[wp] + (st.radius[wp] + 0.5 * gaps)[:, None] * nw
    bp, bf = [np.zeros((0, 2), np.int64)], [np.zeros((0, 3))]
    for b in sim.interactions.bonds:
        fk = getattr(b.model, "pair_forces", None)
        if fk is None or not len(b.pairs):
            continue
        out = np.zeros((len(b.pairs), 3))
        fk(b.view, pv, b.table, b.model_of, 0, out)
        bp.append(b.pairs.astype(np.int64))
        bf.append(out)
    return {"bond_pairs": np.concatenate(bp), "bond_force": np.concatenate(bf),
            "contact_pairs": np.c_[i, j].astype(np.int64), "contact_point": point,
            "contact_normal": n, "contact_force": f,
            "wall_contact_pairs": np.c_[ww, wp].astype(np.int64),
            "wall_contact_point": wpoint, "wall_contact_normal": nw,
            "wall_contact_force": fw}
