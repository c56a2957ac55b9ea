"""Time-step selection of :class:`dem_core.Simulation`: the critical step of the
stiffest contact the scene can form, and the step a scene runs with."""

from __future__ import annotations

import math
import warnings

import numpy as np

from dem_core.config import jit


class TimeStepTooLarge(ValueError):
    """An explicit time step exceeds the critical estimate."""


def damping_factor(model, row) -> float:
    """sqrt(1 + zeta^2) - zeta of a contact model's dashpot (1 without one)."""
    fn = getattr(model, "damping_ratio", None)
    zeta = float(fn(row)) if fn is not None else 0.0
    return math.sqrt(1.0 + zeta * zeta) - zeta if zeta > 0.0 else 1.0


def accuracy_fraction(model, row) -> float:
    """A contact model's requested accuracy as a largest fraction of 2/omega_n (inf)."""
    fn = getattr(model, "accuracy_fraction", None)
    return float(fn(row)) if fn is not None else math.inf


def critical_time_step(sim) -> float:
    """See :func:`time_step_limits` (its first value)."""
    return time_step_limits(sim)[0]


def point_compliance(st) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per particle, the terms of its body's compliance at a contact point on it
    (:func:`pair_mode`): ``P = 1/m + A^2`` [1/kg], ``C = A B`` and ``E = B^2``, with
    ``A^2 = lambda_max([o]x^T I^-1 [o]x)`` (the pebble's centre ``o`` in the principal
    frame, ``I`` the principal moments) and ``B^2 = r^2 / I_min``; A = B = 0 for a body
    whose rotations are held.  For a sphere P = 1/m, C = 0, E = r^2/I."""
    body = st.body
    d = 1.0 / st.body_inertia[body]
    rot_free = (st.fixed_dof[body] & 0b111000) == 0
    a2 = np.zeros(st.n_particles)
    off = np.flatnonzero(np.any(st.offset != 0.0, axis=1) & rot_free)  # spheres: A = 0
    o, do = st.offset[off], d[off]
    # [o]x^T D [o]x, symmetric: its largest eigenvalue (o lies in its null space)
    m = np.empty((len(o), 3, 3))
    x, y, z = o[:, 0], o[:, 1], o[:, 2]
    d1, d2, d3 = do[:, 0], do[:, 1], do[:, 2]
    m[:, 0, 0] = d2 * z * z + d3 * y * y
    m[:, 1, 1] = d1 * z * z + d3 * x * x
    m[:, 2, 2] = d1 * y * y + d2 * x * x
    m[:, 0, 1] = m[:, 1, 0] = -d3 * x * y
    m[:, 0, 2] = m[:, 2, 0] = -d2 * x * z
    m[:, 1, 2] = m[:, 2, 1] = -d1 * y * z
    if len(off):
        a2[off] = np.maximum(np.linalg.eigvalsh(m)[:, 2], 0.0)
    b2 = np.where(rot_free, st.radius**2 * d.max(axis=1), 0.0)
    return st.inv_mass + a2, np.sqrt(a2 * b2), b2


def pair_mode(kn, kt, p, c, e, steps: int = 48) -> np.ndarray:
    """Bound on omega^2 [1/s^2] of one contact of normal and tangential stiffness kn, kt
    [N/m] between rigid bodies, ``p, c, e`` the sums of both ends' :func:`point_compliance`
    terms.  A unit force f = a n + b t (t tangential, s = b^2) through the contact's
    stiffness, g = K^1/2 f, moves the contact point of a body by g/m + I^-1 (x g) x x
    with x = o + r n; |I^-1/2 (x g)| <= A |g| + B sqrt(kt) |b|, so g.W.g <=
    G(s) P + 2 C sqrt(G(s) kt s) + E kt s, G(s) = kn (1 - s) + kt s, summed over both
    bodies.  Its largest value over s in [0, 1] (concave: golden section) bounds the
    contact's stiffest mode from above (48 golden-section steps leave the maximiser within
    1e-10 of [0, 1]; F's curvature grows as s^-3/2 near s = 0, where 32 steps left 2e-8 of
    the value).
    For spheres (C = 0) it is
    max(kn (1/m_i + 1/m_j), kt (1/m_i + 1/m_j + r_i^2/I_i + r_j^2/I_j)), the classical
    normal and sticking modes; for a pebble off its clump's centre it holds the normal
    force's moment and the rotation about each principal axis with its own moment of
    inertia (an elongated clast turns slowly about its short axes)."""
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (kn, kt, p, c, e)))
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(x).reshape(-1) for x in arrays]
    out = np.empty(flat[0].shape[0])
    _pair_mode_kernel(*flat, int(steps), out)
    return out.reshape(shape)


@jit
def _pair_mode_kernel(kn, kt, p, c, e, steps, out):
    """:func:`pair_mode` element by element (golden section where C > 0)."""
    r = 0.5 * (math.sqrt(5.0) - 1.0)
    for i in range(out.shape[0]):
        a, b, pp, cc, ee = kn[i], kt[i], p[i], c[i], e[i]
        best = max(a * pp, b * pp + ee * b)  # s = 0 and s = 1
        if cc > 0.0:
            lo, hi = 0.0, 1.0
            x1, x2 = hi - r, r
            h1, h2 = a * (1.0 - x1) + b * x1, a * (1.0 - x2) + b * x2
            f1 = h1 * pp + 2.0 * cc * math.sqrt(max(h1 * b * x1, 0.0)) + ee * b * x1
            f2 = h2 * pp + 2.0 * cc * math.sqrt(max(h2 * b * x2, 0.0)) + ee * b * x2
            for _ in range(steps):
                if f1 < f2:  # the maximum lies in [x1, hi]
                    lo, x1, f1 = x1, x2, f2
                    x2 = lo + r * (hi - lo)
                    h2 = a * (1.0 - x2) + b * x2
                    f2 = h2 * pp + 2.0 * cc * math.sqrt(max(h2 * b * x2, 0.0)) + ee * b * x2
                else:
                    hi, x2, f2 = x2, x1, f1
                    x1 = hi - r * (hi - lo)
                    h1 = a * (1.0 - x1) + b * x1
                    f1 = h1 * pp + 2.0 * cc * math.sqrt(max(h1 * b * x1, 0.0)) + ee * b * x1
            best = max(best, f1, f2)
        out[i] = best


def time_step_limits(sim) -> tuple[float, float]:
    """Critical time step 2/omega_max [s] of the stiffest single contact the scene can
    form, from masses, inertias and each model's normal, tangential and moment
    stiffness.  The translational and rotational modes of a contact's force are bounded
    by :func:`pair_mode` (for two spheres: normal ``k_n (1/m_i + 1/m_j)``; sticking
    tangential with rotation ``k_t (1/m_i + 1/m_j + r_i^2/I_i + r_j^2/I_j)``, for a
    sphere on a wall 3.5 k_t/m, faster than the normal mode when kr < 3.5); the
    bending/twisting modes by ``k_bend (1/I_i + 1/I_j)``.  A viscous dashpot of
    critical-damping ratio zeta (a model's optional ``damping_ratio(row)``) lowers the
    stability limit of the explicit step to ``2/omega (sqrt(1 + zeta^2) - zeta)`` (the
    central-difference bound with damping): 0.70 x at zeta = 0.36, 0.62 x at zeta = 0.50
    (restitution 0.3 of a full and of a no-tension linear dashpot), 0.10 x at zeta = 4.8
    (restitution 0.01, no tension: an overdamped contact).  A dense packing has several
    contacts per body: choose ``safety_factor`` accordingly (0.25 by default).

    Returns (critical [s], accuracy [s]): the second is the largest step that keeps the
    accuracy a contact law was asked for (``accuracy_fraction(row)`` x 2/omega_n of its
    stiffest normal mode; inf when none was asked), which an automatic step respects."""
    w2, accuracy = particle_modes(sim)
    omega2 = float(w2.max()) if w2.size else 0.0
    return (2.0 / math.sqrt(omega2) if omega2 > 0 else math.inf), accuracy


def particle_modes(sim, own: bool = False, cache: dict | None = None) -> tuple[np.ndarray, float]:
    """Per particle, the largest omega^2 [1/s^2] (over its damping factor squared) of a
    single contact or bond it can form (:func:`time_step_limits`), and the accuracy
    limit [s].  ``own``: the same contacts and bonds with the partner held still (its
    compliance left out): the particle's own share of each mode (mass scaling).
    ``cache``: a dict that keeps the laws' stiffnesses between calls on a scene whose
    radii and laws do not change in between (masses may)."""
    st = sim.state
    inv_m = st.inv_mass
    body = st.body
    I_min = st.body_inertia.min(axis=1)[body]
    rot_free = (st.fixed_dof[body] & 0b111000) == 0
    inv_I = np.where(rot_free, 1.0 / I_min, 0.0)
    cp, cc, ce = point_compliance(st)
    out = np.zeros(st.n_particles)
    accuracy = math.inf
    members = {int(g): np.flatnonzero(st.group == g) for g in range(sim.n_groups)}
    for b in sim.interactions.bindings:
        for g1, sel in members.items():
            if not len(sel):
                continue
            for g2 in range(sim.n_groups):
                if sim.model_of[g1, g2] != b.model_id:
                    continue
                row = b.table[g1, g2]
                partner_sel = members[g2]
                # a particle pair needs two different bodies; the partner's terms are
                # the group's largest (the radius, for the stiffness, the most compliant's)
                pb = body[partner_sel]
                if len(pb) and (g1 != g2 or pb.min() != pb.max()):
                    q = partner_sel[np.argmax(cp[partner_sel] + 2.0 * cc[partner_sel]
                                              + ce[partner_sel])]
                    partners = [(st.radius[q], 0.0, 0.0, 0.0, 0.0) if own else
                                (st.radius[q], cp[partner_sel].max(), cc[partner_sel].max(),
                                 ce[partner_sel].max(), inv_I[partner_sel].max())]
                else:
                    partners = []
                if np.any((sim.wall_group == g2) & (sim.wall_kind >= 0)):
                    partners.append((None, 0.0, 0.0, 0.0, 0.0))
                damp = damping_factor(b.model, row) ** 2
                frac = accuracy_fraction(b.model, row)
                # the law's stiffness once per distinct radius of g1, the modes vectorised
                # over its particles (a clump specimen has about one radius per pebble)
                got = None if cache is None else cache.get(("radii", g1))
                if got is None:
                    got = np.unique(st.radius[sel], return_inverse=True)
                    if cache is not None:
                        cache[("radii", g1)] = got
                r_u, idx = got
                for rj, pj, cj, ej, iIj in partners:
                    rj_ = None if rj is None else float(rj)
                    key = (id(b), int(g1), int(g2), rj_)
                    k = None if cache is None else cache.get(key)
                    if k is None:
                        k = np.array([b.model.stiffness(row, float(ri), rj_) for ri in r_u],
                                     dtype=np.float64)[idx]
                        if cache is not None:
                            cache[key] = k
                    w = pair_mode(k[:, 0], k[:, 1], cp[sel] + pj, cc[sel] + cj, ce[sel] + ej)
                    w_r = np.maximum(k[:, 2], k[:, 3]) * (inv_I[sel] + iIj)
                    out[sel] = np.maximum(out[sel], np.maximum(w, w_r) / damp)
                    w_n = k[:, 0] * (inv_m[sel] + (0.0 if rj is None else inv_m[partner_sel].max()))
                    if math.isfinite(frac) and w_n.size and float(w_n.max()) > 0.0:
                        accuracy = min(accuracy, frac * 2.0 / math.sqrt(float(w_n.max())))
    for bs in sim.interactions.bonds:
        row = bs.row
        i, j = bs.pairs[:, 0], bs.pairs[:, 1]
        damp = damping_factor(bs.model, row) ** 2
        for ri in np.unique(st.radius[i]):
            kn_, ks_, kb_, kt_ = bs.model.stiffness(row, float(ri), float(ri))
            if own:  # each end's share, the other held
                for a in (i, j):
                    w = pair_mode(kn_, ks_, cp[a], cc[a], ce[a])
                    np.maximum.at(out, a, np.maximum(w, max(kb_, kt_) * inv_I[a]) / damp)
                continue
            w = pair_mode(kn_, ks_, cp[i] + cp[j], cc[i] + cc[j], ce[i] + ce[j])
            w = np.maximum(w, max(kb_, kt_) * (inv_I[i] + inv_I[j])) / damp
            np.maximum.at(out, i, w)
            np.maximum.at(out, j, w)
    return out, accuracy


def choose_time_step(sim) -> float:
    """The time step of a scene being prepared: ``safety_factor`` x critical (and no
    more than a contact law's accuracy asks), or the requested one, refused above the
    critical step unless forced and warned of above the accuracy limit.  Mass scaling
    (``sim.mass_scaling``) is applied first."""
    if sim.mass_scaling is not None:  # dem_core.mass_scaling.MassScaling
        sim.mass_scaling.apply(sim)
    crit, accuracy = time_step_limits(sim)
    sim.dt_critical = crit
    if sim.requested_dt is None:
        if not math.isfinite(crit):
            raise TimeStepTooLarge("no stiffness in the scene to derive a time step from: give dt [s]")
        return min(sim.safety_factor * crit, accuracy)
    dt = float(sim.requested_dt)
    if dt > accuracy:
        warnings.warn(f"time step {dt:.4g} s is above {accuracy:.4g} s, the step that keeps the "
                      "accuracy a contact law was asked for (restitution_tolerance); the "
                      "automatic time step (dt: auto) respects it", stacklevel=2)
    if not dt > 0:
        raise TimeStepTooLarge(f"time step must be > 0 [s], got {dt}")
    if dt > crit and not sim.force_time_step:
        raise TimeStepTooLarge(
            f"time step {dt:.4g} s is above the critical time step {crit:.4g} s "
            f"(2/omega_max of the stiffest contact; ratio {dt / crit:.3g}); use dt <= "
            f"{sim.safety_factor * crit:.4g} s (safety factor {sim.safety_factor}), "
            f"or force it (force_time_step=True) to study instability")
    return dt


def recheck_time_step(sim) -> None:
    """After the scene changed (particles, bonds or contacts added or changed, mass
    scaling): a new critical step; an automatic time step follows it (down, or up when
    the scene became softer or heavier), an explicit one above it is refused
    (:class:`TimeStepTooLarge`)."""
    if sim.mass_scaling is not None:
        sim.mass_scaling.apply(sim)
    crit, accuracy = time_step_limits(sim)
    sim.dt_critical = crit
    if sim.requested_dt is None:
        sim.dt = min(sim.safety_factor * crit, accuracy)
    elif sim.dt > crit and not sim.force_time_step:
        raise TimeStepTooLarge(
            f"time step {sim.dt:.4g} s is above the critical time step {crit:.4g} s of the "
            "scene with what was added; use a smaller dt")
