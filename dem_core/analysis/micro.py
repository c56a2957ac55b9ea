"""Grain-scale measures of one snapshot (the paper's section 5; Figs. 21, 24-27), numpy
over flat arrays.  ``sel`` is a (nb,) bool mask of the clasts analysed
(:meth:`Snapshot.bodies_of`); compression is positive; SI units.

Conventions (stated once, used by every function here):

* a *contact point* is a pebble pair of two different bodies carrying force; a *clast
  contact* is a pair of clasts touching through one or more contact points (counted once);
* the coordination number is CN = 2 N_c / N over the clasts (clast contacts only, walls
  and the membrane not counted); without rattlers (clasts with 0 or 1 clast contacts,
  which carry no load in a static packing) it is Thornton's mechanical coordination
  number CN_m = (2 N_c - N_1) / (N - N_0 - N_1);
* the connectivity C of a clast is its number of clast contacts; P(C >= 4) the fraction of
  clasts with C >= 4 (Fig. 26a);
* a contact point slides when |F_t| >= (1 - tol) mu F_n with F_n > 0 (F_n, F_t the normal
  and tangential parts of its force, mu its law's friction coefficient); S_P is the
  percentage of sliding clast-clast contact points (Fig. 26b): the Coulomb law acts at
  each point;
* the particle stress (Eq. 27) is sigma_ij = (1/V) sum_c f_i r_j over every contact of
  the clast (other clasts, walls, membrane, bonds), f the force on the clast and r the
  vector from the contact point to the clast's centre of mass, V its mesh volume;
* the major principal axis of a clast is the axis of its smallest principal moment of
  inertia (its longest dimension).
"""

from __future__ import annotations

import numpy as np

from dem_core.analysis.snapshot import Snapshot


def clast_contact_points(snap: Snapshot, sel: np.ndarray) -> dict:
    """The contact points between two different selected clasts: ``i``, ``j`` (pebbles),
    ``bi``, ``bj`` (bodies), ``point`` [m], ``normal`` (i to j), ``force`` [N] (on i),
    ``friction``."""
    c = snap.need_contacts()
    ij = c["contact_pairs"].reshape(-1, 2)
    bi, bj = snap.body[ij[:, 0]], snap.body[ij[:, 1]]
    keep = (bi != bj) & sel[bi] & sel[bj]
    return {"i": ij[keep, 0], "j": ij[keep, 1], "bi": bi[keep], "bj": bj[keep],
            "point": c["contact_point"].reshape(-1, 3)[keep],
            "normal": c["contact_normal"].reshape(-1, 3)[keep],
            "force": c["contact_force"].reshape(-1, 3)[keep],
            "friction": np.asarray(c["contact_friction"]).ravel()[keep]}


def clast_pairs(snap: Snapshot, sel: np.ndarray, points: dict | None = None) -> dict:
    """The clast contacts (each pair of clasts once): ``a`` < ``b`` (bodies), ``force``
    [N] (the sum over its contact points, on ``a``), ``points`` (its contact points)."""
    p = clast_contact_points(snap, sel) if points is None else points
    a, b = np.minimum(p["bi"], p["bj"]), np.maximum(p["bi"], p["bj"])
    f = np.where((p["bi"] == a)[:, None], p["force"], -p["force"])
    key = a.astype(np.int64) * snap.n_bodies + b
    uniq, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    force = np.zeros((len(uniq), 3))
    np.add.at(force, inv.ravel(), f)
    return {"a": uniq // snap.n_bodies, "b": uniq % snap.n_bodies, "force": force,
            "points": count}


def coordination(snap: Snapshot, sel: np.ndarray, pairs: dict | None = None) -> dict:
    """CN, CN without rattlers, the connectivity of each selected clast and P(C >= 4)
    (conventions: module doc)."""
    pr = clast_pairs(snap, sel) if pairs is None else pairs
    conn = np.bincount(np.r_[pr["a"], pr["b"]], minlength=snap.n_bodies)[sel]
    n, nc = int(sel.sum()), len(pr["a"])
    n0, n1 = int(np.sum(conn == 0)), int(np.sum(conn == 1))
    return {"coordination_number": 2.0 * nc / n if n else np.nan,
            "coordination_number_no_rattlers": ((2.0 * nc - n1) / (n - n0 - n1)
                                                if n - n0 - n1 > 0 else np.nan),
            "connectivity": conn, "p_c4": float(np.mean(conn >= 4)) if n else np.nan,
            "clast_contacts": nc, "rattlers": n0 + n1}


def normal_tangential(force: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F_n, |F_t|) of forces on i with unit normals i -> j: F_n > 0 in compression."""
    fn_signed = np.einsum("ij,ij->i", force, normal)
    ft = force - fn_signed[:, None] * normal
    return -fn_signed, np.linalg.norm(ft, axis=1)


def sliding_percent(points: dict, tol: float = 1e-3) -> float:
    """S_P [%]: the percentage of contact points at the Coulomb limit (module doc); NaN
    without contact points or when their law has no friction coefficient."""
    if not len(points["force"]):
        return float("nan")
    fn, ft = normal_tangential(points["force"], points["normal"])
    mu = points["friction"]
    if np.all(np.isnan(mu)):
        return float("nan")
    sliding = (fn > 0.0) & (ft >= (1.0 - tol) * mu * fn)
    return 100.0 * float(np.mean(sliding))


def particle_stress(snap: Snapshot) -> np.ndarray:
    """(nb, 3, 3) [Pa] the average stress tensor of every body (Eq. 27; module doc),
    from every contact point, wall contact and bond of its pebbles."""
    c = snap.need_contacts()
    nb = snap.n_bodies
    xb = snap.body_position
    s = np.zeros((nb, 3, 3))

    def add(particle, force, point):
        b = snap.body[particle]
        r = xb[b] - point
        np.add.at(s, b, np.einsum("ni,nj->nij", force, r))

    ij = c["contact_pairs"].reshape(-1, 2)
    if len(ij):
        f, x = c["contact_force"].reshape(-1, 3), c["contact_point"].reshape(-1, 3)
        add(ij[:, 0], f, x)
        add(ij[:, 1], -f, x)
    wp = c["wall_contact_pairs"].reshape(-1, 2)
    if len(wp):
        add(wp[:, 1], c["wall_contact_force"].reshape(-1, 3), c["wall_contact_point"].reshape(-1, 3))
    bp = c.get("bond_pairs", np.zeros((0, 2), np.int64)).reshape(-1, 2)
    if len(bp):
        i, j = bp[:, 0], bp[:, 1]
        ri, rj = snap.radius[i], snap.radius[j]
        x = snap.position[i] + (ri / (ri + rj))[:, None] * (snap.position[j] - snap.position[i])
        fb = c["bond_force"].reshape(-1, 3)
        add(i, fb, x)
        add(j, -fb, x)
    return s / snap.body_volume[:, None, None]


def average_stress(sigma_p: np.ndarray, snap: Snapshot, sel: np.ndarray, volume: float) -> np.ndarray:
    """(3, 3) [Pa] the specimen's average stress sum_p V_p sigma_p / V over the selected
    clasts, V the specimen volume [m^3] (the clasts and their voids)."""
    v = snap.body_volume[sel]
    return np.einsum("n,nij->ij", v, sigma_p[sel]) / float(volume)


def psr(sigma_p: np.ndarray, snap: Snapshot, sel: np.ndarray, zone: float = 1.0 / 3.0) -> dict:
    """The particle stress ratio (Eq. 28): the mean sigma_zz of the clasts whose centre is
    in the top ``zone`` fraction of the specimen's height over that of the bottom zone
    (the height spanned by the selected clasts' pebbles)."""
    peb = sel[snap.body]
    zlo = float(np.min(snap.position[peb, 2] - snap.radius[peb]))
    zhi = float(np.max(snap.position[peb, 2] + snap.radius[peb]))
    z = snap.body_position[:, 2]
    h = zone * (zhi - zlo)
    top, bottom = sel & (z >= zhi - h), sel & (z <= zlo + h)
    st = float(np.mean(sigma_p[top, 2, 2])) if top.any() else np.nan
    sb = float(np.mean(sigma_p[bottom, 2, 2])) if bottom.any() else np.nan
    return {"psr": st / sb if sb else np.nan, "sigma_zz_top": st, "sigma_zz_bottom": sb}


def major_axes(snap: Snapshot, sel: np.ndarray) -> np.ndarray:
    """(m, 3) the world direction of each selected clast's major principal axis."""
    k = np.argmin(snap.body_inertia[sel], axis=1)
    return snap.body_axes[sel][np.arange(int(sel.sum())), k]


#: plane name -> the two world components it shows
PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


def rose(directions: np.ndarray, plane: str, bins: int = 18) -> np.ndarray:
    """The orientation distribution of axes (m, 3) projected on ``plane`` (``xy``,
    ``xz``, ``yz``): ``bins`` bins over [0, pi) of the angle from the plane's first axis
    (an axis has no sign), bin 0 centred on angle 0; each axis weighted by the length of
    its projection (an axis normal to the plane counts nothing); normalised to sum 1
    (zeros when nothing projects)."""
    a, b = PLANES[plane]
    u, v = directions[:, a], directions[:, b]
    w = np.hypot(u, v)
    width = np.pi / bins
    theta = np.mod(np.arctan2(v, u) + 0.5 * width, np.pi)
    k = np.minimum((theta / width).astype(np.int64), bins - 1)
    h = np.bincount(k, weights=w, minlength=bins)
    total = h.sum()
    return h / total if total > 0 else h


def fabric(normals: np.ndarray) -> dict:
    """The fabric tensor phi = <n n> of unit contact normals (m, 3), its deviator and the
    anisotropy sqrt(3/2 phi':phi') (0: isotropic, 1: every normal along one line; the
    a_c = 15/2 phi' convention of Ouadfel and Rothenburg gives 7.5 x this)."""
    if not len(normals):
        return {"fabric": np.full((3, 3), np.nan), "anisotropy": np.nan}
    phi = np.einsum("ni,nj->ij", normals, normals) / len(normals)
    dev = phi - np.trace(phi) / 3.0 * np.eye(3)
    return {"fabric": phi, "anisotropy": float(np.sqrt(1.5 * np.sum(dev * dev)))}


def rotation_angles(q0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(m,) [rad] in [0, pi]: the angle of the rotation that takes orientations ``q0`` to
    ``q`` (quaternions (m, 4) w, x, y, z; the net rotation since the reference)."""
    w0, v0 = q0[:, 0], q0[:, 1:]
    w1, v1 = q[:, 0], q[:, 1:]
    # q * conj(q0)
    w = w1 * w0 + np.einsum("ij,ij->i", v1, v0)
    v = -w1[:, None] * v0 + w0[:, None] * v1 - np.cross(v1, v0)
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w))


def rotation_distribution(angles: np.ndarray, volume: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The rotational distribution of Zhu and Yin (2019): for each omega [rad], the volume
    fraction of clasts that turned by more than omega (Fig. 27b)."""
    order = np.argsort(angles)
    a, v = angles[order], volume[order]
    below = np.r_[0.0, np.cumsum(v)]  # volume with angle <= a[k - 1]
    k = np.searchsorted(a, omega, side="right")
    return 1.0 - below[k] / below[-1]


def slice_displacements(snap: Snapshot, ref: Snapshot, sel: np.ndarray,
                        half_thickness: float | None = None) -> dict:
    """Displacement vectors of the clast centres since ``ref`` in the vertical x-z slice
    |y - y_c| <= half_thickness around the clasts' mean y (default: one mean equivalent
    clast diameter): ``x``, ``z`` [m] (the reference positions), ``dx``, ``dz`` [m]."""
    if half_thickness is None:
        half_thickness = float(np.mean((6.0 / np.pi * snap.body_volume[sel]) ** (1.0 / 3.0)))
    x0, x1 = ref.body_position[sel], snap.body_position[sel]
    inside = np.abs(x0[:, 1] - x0[:, 1].mean()) <= half_thickness
    d = x1 - x0
    return {"x": x0[inside, 0], "z": x0[inside, 2], "dx": d[inside, 0], "dz": d[inside, 2],
            "half_thickness": half_thickness}


def strong_network(snap: Snapshot, pairs: dict) -> dict:
    """The strong force network (Fig. 21a): the clast contacts whose force exceeds the mean,
    as segments between the clast centres ``start``, ``end`` (k, 3) [m] and ``force``
    (k,) [N] (magnitude); ``mean_force`` [N]."""
    mag = np.linalg.norm(pairs["force"], axis=1)
    mean = float(mag.mean()) if len(mag) else np.nan
    strong = mag > mean
    return {"start": snap.body_position[pairs["a"][strong]],
            "end": snap.body_position[pairs["b"][strong]], "force": mag[strong],
            "mean_force": mean}
