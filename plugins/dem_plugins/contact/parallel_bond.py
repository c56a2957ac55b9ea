"""Contact model ``parallel_bond``: the paper's simplified linear parallel bond (Eq. 12-15).

PFC's linear parallel bond with its linear component removed (stiffness zero): a bonded
pair carries only the bond, an elastic beam of radius ``R`` between the two particles
(no force from the overlap of bonded neighbours, which the core keeps out of contact
detection).  With ``A = pi R^2``, ``I = pi R^4 / 4``, ``J = pi R^4 / 2``::

    F_n = A kn u_n    (Eq. 12)       M_b = I kn theta_b    (Eq. 14)
    F_s = A kt u_s    (Eq. 13)       M_t = J kt theta_t    (Eq. 15)

``kn``, ``kt`` are stiffnesses per area [Pa/m]; ``R = radius`` or
``radius_multiplier * min(r_i, r_j)`` (default: the smaller particle radius, half the
membrane thickness as in the paper).

Kinematics and signs.  ``n = (x_j - x_i) / d`` with ``d = |x_j - x_i|``; the bond centre is
``c = x_i + l_i n`` with ``l_i = (d + r_i - r_j) / 2``, ``l_j = d - l_i`` (the middle of the
overlap, as for a contact).  Everything is measured as *j relative to i*:

* ``du_n = d_new - d_old`` (> 0: opening).  The change of the centre distance is the
  leapfrog's exact normal increment; it equals ``(v_j - v_i).n dt`` to second order in the
  bond's rotation per step and makes the normal force exactly ``A kn (d - d_0)``.
* ``du_s``: the tangential part (plane of ``n_new``) of the velocity of j's material point
  at ``c`` relative to i's, times ``dt``; the lever arms use the mid-step normal
  ``(n_old + n_new) / 2`` (the velocities are half-step values), which makes the spurious
  shear of a rigid rotation third order in the rotation per step.
* ``dtheta = (w_j - w_i) dt``; ``dtheta_t = dtheta . n_new`` (twist), ``dtheta_b`` the rest.

History (11 values per bond, world frame), updated every step:

* 0-2 ``F``: bond force on particle j [N] (the opposite acts on i), at ``c``;
* 3-5 ``M``: bond moment on particle j [N m] (the opposite acts on i);
* 6-8 the unit normal of the last update (all zero: the bond was never updated);
* 9 the centre distance of the last update [m];
* 10 broken flag (1: the bond has broken and carries nothing any more).

One update: ``F`` and ``M`` are turned with the bond, first by the smallest rotation that
takes ``n_old`` to ``n_new`` (which carries the normal part exactly along; computed as two
reflections, ``v + 2 (n_old.v) n_new - (a.v) a / (1 + n_old.n_new)`` with
``a = n_old + n_new``, a third cheaper than the rotation matrix), then about ``n_new`` by
the mean spin of the two particles about the bond, ``(w_i + w_j)/2 . a/2 dt`` (the
mid-step axis ``a/2`` is left unnormalised: its length is 1 less a term of second order
in the bond's rotation per step); then the increments are added, each resisting the
relative motion of j::

    F += -A kn du_n n - A kt du_s        M += -J kt dtheta_t n - I kn dtheta_b

The first update of a bond only records ``n`` and ``d``: a bond formed at the current
positions carries no load (with the leapfrog the velocities seen then belong to the step
*before* the bond existed).  On j the bond applies ``F`` at ``c`` and ``M``, i.e. the
torque ``M + (c - x_j) x F``; on i ``-F`` at ``c`` and ``-M``.  Momentum and angular
momentum are conserved; in the small-strain limit the law derives from the energy
``F_n^2/(2 A kn) + |F_s|^2/(2 A kt) + M_t^2/(2 J kt) + |M_b|^2/(2 I kn)``.

Optional viscous damping (``damping`` = critical damping ratio zeta, default 0: the paper
uses local damping only): ``-2 zeta sqrt(A kn m_eff) v_n n - 2 zeta sqrt(A kt m_eff) v_s``
on j (``m_eff = 1/(1/m_i + 1/m_j)``), not kept in the history and not counted in the
strength.

Strength (optional, default unbreakable as in the paper): with the signed normal force
``F_n = -F.n`` (> 0 in tension), ``sigma = F_n/A + |M_b| R/I`` (largest tensile stress of the
section) and ``tau = |F_s|/A + |M_t| R/J``; the bond breaks in the update where
``sigma > tensile_strength`` or ``tau > shear_strength`` and applies nothing from then on
(a compressed bond can only break by bending or shear).  *Limitation*: the core keeps a
bonded pair out of contact detection for good, so a broken pair does not touch as a
contact either; fine for the paper's unbreakable membrane, not for fracture studies.

``stats``: each intact bond counts as an active contact with its ``|F|`` in the force sum
(the unbalanced-force ratio sees bonds); the overlap of bonded neighbours is by
construction (0.56 radius for the paper's spacing of 0.72 diameters) and is not
reported, so it never trips the core's overlap monitor.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.config import jit, pjit
from dem_core.kernels.pairs import STAT_ACTIVE, STAT_FORCE_SUM, dot3, fma, relative_velocity

# coefficient row layout
C_KN, C_KS, C_RADIUS, C_MULT, C_TENSILE, C_SHEAR, C_ZETA = range(7)
N_COEFFICIENTS = 7
# history layout
H_F, H_M, H_N, H_D, H_BROKEN = 0, 3, 6, 9, 10
HISTORY_WIDTH = 11


class Params(BaseModel):
    """Parameters of one bond set (every bond of the set uses them)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    normal_stiffness: float = Field(
        ..., gt=0, description="bond normal stiffness per area kn [Pa/m] (Eq. 12, 14)")
    shear_stiffness: float = Field(
        ..., ge=0, description="bond shear (tangential) stiffness per area kt [Pa/m] (Eq. 13, 15)")
    radius: float | None = Field(
        None, gt=0, description="bond radius R [m]; or give radius_multiplier")
    radius_multiplier: float | None = Field(
        None, gt=0, description="lambda [-]: R = lambda min(r_i, r_j) (default 1 when radius "
                                "is not given)")
    tensile_strength: float | None = Field(
        None, gt=0, description="tensile strength [Pa] (default: unbreakable)")
    shear_strength: float | None = Field(
        None, gt=0, description="shear strength [Pa] (default: unbreakable)")
    damping: float = Field(
        0.0, ge=0, le=1, description="critical damping ratio zeta [-] of a viscous dashpot on "
                                     "the normal and shear relative velocity (default 0)")

    @model_validator(mode="after")
    def _one_radius_form(self):
        if self.radius is not None and self.radius_multiplier is not None:
            raise ValueError("give either radius [m] or radius_multiplier [-] (R = lambda "
                             "min(r_i, r_j)), not both")
        return self


def pack(p: Params) -> np.ndarray:
    """Coefficient row of a bond set (done once at set-up)."""
    row = np.zeros(N_COEFFICIENTS)
    row[C_KN] = p.normal_stiffness
    row[C_KS] = p.shear_stiffness
    if p.radius is not None:
        row[C_RADIUS], row[C_MULT] = p.radius, 0.0
    else:
        row[C_RADIUS] = 0.0
        row[C_MULT] = 1.0 if p.radius_multiplier is None else p.radius_multiplier
    row[C_TENSILE] = math.inf if p.tensile_strength is None else p.tensile_strength
    row[C_SHEAR] = math.inf if p.shear_strength is None else p.shear_strength
    row[C_ZETA] = p.damping
    return row


@jit(inline="always")
def _bond_radius(radius, multiplier, ri, rj):
    return radius if radius > 0.0 else multiplier * min(ri, rj)


def section(row: np.ndarray, r_i: float, r_j: float) -> tuple[float, float, float, float]:
    """(R [m], A [m^2], I [m^4], J [m^4]) of the bond between radii ``r_i``, ``r_j``."""
    rb = float(row[C_RADIUS]) if row[C_RADIUS] > 0.0 else float(row[C_MULT]) * min(r_i, r_j)
    r2 = rb * rb
    return rb, math.pi * r2, 0.25 * math.pi * r2 * r2, 0.5 * math.pi * r2 * r2


def stiffness(row: np.ndarray, r_i: float, r_j: float | None) -> tuple[float, float, float, float]:
    """(kn A [N/m], kt A [N/m], kn I [N m/rad], kt J [N m/rad]) of a bond, for the core's
    critical time step (``r_j=None`` is read as ``r_i``: bonds have no walls)."""
    _, a, i2, j2 = section(row, r_i, r_i if r_j is None else r_j)
    return row[C_KN] * a, row[C_KS] * a, row[C_KN] * i2, row[C_KS] * j2


@jit(inline="always")
def _rotate_about(vx, vy, vz, nx, ny, nz, ca, sa):
    """Turn v about unit n by the angle with cosine ca and sine sa."""
    nv = (nx * vx + ny * vy + nz * vz) * (1.0 - ca)
    return (ca * vx + sa * (ny * vz - nz * vy) + nv * nx,
            ca * vy + sa * (nz * vx - nx * vz) + nv * ny,
            ca * vz + sa * (nx * vy - ny * vx) + nv * nz)


@pjit
def pair_kernel(contacts, particles, table, model_of, model_id, dt, out):
    """Update and apply every bond of the set (see the module docstring for the law and
    :mod:`dem_core.kernels.pairs` for the contract)."""
    pi_ = contacts.pair_i
    pj_ = contacts.pair_j
    hist = contacts.hist
    chunks = contacts.chunks
    pos = particles.position
    vel = particles.velocity
    omg = particles.angular_velocity
    rad = particles.radius
    grp = particles.group
    invm = particles.inv_mass
    force = out.force
    torque = out.torque
    stats = out.stats
    # (fields unpacked before prange: see dem_core.kernels.pairs)
    for t in numba.prange(chunks.shape[0] - 1):
        fsum = 0.0
        nact = 0.0
        for k in range(chunks[t], chunks[t + 1]):
            i = pi_[k]
            j = pj_[k]
            gi = grp[i]
            gj = grp[j]
            if model_of[gi, gj] != model_id or hist[k, H_BROKEN] != 0.0:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            dz = pos[j, 2] - pos[i, 2]
            d2 = dot3(dx, dy, dz, dx, dy, dz)
            if d2 == 0.0:  # coincident centres: no direction, nothing to apply
                continue
            d = math.sqrt(d2)
            inv_d = 1.0 / d
            nx = dx * inv_d
            ny = dy * inv_d
            nz = dz * inv_d
            ri = rad[i]
            rj = rad[j]
            li = 0.5 * (d + ri - rj)
            lj = d - li
            row = table[gi, gj]
            kn = row[C_KN]
            ks = row[C_KS]
            rb = _bond_radius(row[C_RADIUS], row[C_MULT], ri, rj)
            area = math.pi * rb * rb
            i2 = 0.25 * area * rb * rb
            j2 = 2.0 * i2
            fx = hist[k, H_F]
            fy = hist[k, H_F + 1]
            fz = hist[k, H_F + 2]
            mx = hist[k, H_M]
            my = hist[k, H_M + 1]
            mz = hist[k, H_M + 2]
            ox = hist[k, H_N]
            oy = hist[k, H_N + 1]
            oz = hist[k, H_N + 2]
            if ox == 0.0 and oy == 0.0 and oz == 0.0:
                pass  # first update: record the geometry only (no load at formation)
            else:
                # turn F, M with the bond: the smallest rotation n_old -> n_new, as the
                # two reflections v -> v + 2 (o.v) n - (a.v) a / (1 + c) with a = o + n
                c = dot3(ox, oy, oz, nx, ny, nz)
                ax = ox + nx
                ay = oy + ny
                az = oz + nz
                if c > -0.999999:
                    q = -1.0 / (1.0 + c)
                    tf = 2.0 * dot3(ox, oy, oz, fx, fy, fz)
                    sf = q * dot3(ax, ay, az, fx, fy, fz)
                    fx = fma(sf, ax, fma(tf, nx, fx))
                    fy = fma(sf, ay, fma(tf, ny, fy))
                    fz = fma(sf, az, fma(tf, nz, fz))
                    tm = 2.0 * dot3(ox, oy, oz, mx, my, mz)
                    sm = q * dot3(ax, ay, az, mx, my, mz)
                    mx = fma(sm, ax, fma(tm, nx, mx))
                    my = fma(sm, ay, fma(tm, ny, my))
                    mz = fma(sm, az, fma(tm, nz, mz))
                # the mid-step axis (o + n) / 2, left unnormalised (its length is
                # 1 - O(rotation per step ^ 2)), for the spin and the lever arms
                ax *= 0.5
                ay *= 0.5
                az *= 0.5
                wix = omg[i, 0]
                wiy = omg[i, 1]
                wiz = omg[i, 2]
                wjx = omg[j, 0]
                wjy = omg[j, 1]
                wjz = omg[j, 2]
                # then about n by the mean spin of the two particles about the bond
                spin = 0.5 * dt * dot3(wix + wjx, wiy + wjy, wiz + wjz, ax, ay, az)
                if spin != 0.0:
                    if abs(spin) < 1e-3:  # the usual case (omega dt): the series is exact
                        s2 = spin * spin  # to round-off (next terms < 2e-21) and far
                        ca = 1.0 - 0.5 * s2 * (1.0 - s2 / 12.0)  # cheaper than cos, sin
                        sa = spin * (1.0 - s2 / 6.0 * (1.0 - s2 / 20.0))
                    else:
                        ca = math.cos(spin)
                        sa = math.sin(spin)
                    fx, fy, fz = _rotate_about(fx, fy, fz, nx, ny, nz, ca, sa)
                    mx, my, mz = _rotate_about(mx, my, mz, nx, ny, nz, ca, sa)
                # increments (j relative to i): the velocity of j's material point at c
                # relative to i's, lever arms along the mid-step axis
                px = fma(li, wix, lj * wjx)
                py = fma(li, wiy, lj * wjy)
                pz = fma(li, wiz, lj * wjz)
                ux = vel[j, 0] - vel[i, 0] - fma(py, az, -pz * ay)
                uy = vel[j, 1] - vel[i, 1] - fma(pz, ax, -px * az)
                uz = vel[j, 2] - vel[i, 2] - fma(px, ay, -py * ax)
                un = dot3(ux, uy, uz, nx, ny, nz)
                fn_inc = kn * area * (d - hist[k, H_D])
                fs_k = ks * area * dt
                fx -= fma(fn_inc, nx, fs_k * fma(-un, nx, ux))
                fy -= fma(fn_inc, ny, fs_k * fma(-un, ny, uy))
                fz -= fma(fn_inc, nz, fs_k * fma(-un, nz, uz))
                tx = (wjx - wix) * dt
                ty = (wjy - wiy) * dt
                tz = (wjz - wiz) * dt
                tn = dot3(tx, ty, tz, nx, ny, nz)
                ktn = ks * j2 * tn
                kb_ = kn * i2
                mx -= fma(ktn, nx, kb_ * fma(-tn, nx, tx))
                my -= fma(ktn, ny, kb_ * fma(-tn, ny, ty))
                mz -= fma(ktn, nz, kb_ * fma(-tn, nz, tz))
                # strength (unbreakable by default: infinite strengths, nothing to check)
                if row[C_TENSILE] < math.inf or row[C_SHEAR] < math.inf:
                    fn_t = -dot3(fx, fy, fz, nx, ny, nz)  # > 0: tension
                    mt = dot3(mx, my, mz, nx, ny, nz)
                    sx = fx + fn_t * nx
                    sy = fy + fn_t * ny
                    sz = fz + fn_t * nz
                    bx = mx - mt * nx
                    by = my - mt * ny
                    bz = mz - mt * nz
                    sigma = fn_t / area + math.sqrt(dot3(bx, by, bz, bx, by, bz)) * rb / i2
                    tau = math.sqrt(dot3(sx, sy, sz, sx, sy, sz)) / area + abs(mt) * rb / j2
                    if sigma > row[C_TENSILE] or tau > row[C_SHEAR]:
                        for h in range(H_BROKEN):
                            hist[k, h] = 0.0
                        hist[k, H_BROKEN] = 1.0
                        continue
            hist[k, H_F] = fx
            hist[k, H_F + 1] = fy
            hist[k, H_F + 2] = fz
            hist[k, H_M] = mx
            hist[k, H_M + 1] = my
            hist[k, H_M + 2] = mz
            hist[k, H_N] = nx
            hist[k, H_N + 1] = ny
            hist[k, H_N + 2] = nz
            hist[k, H_D] = d
            zeta = row[C_ZETA]
            if zeta > 0.0:
                isum = invm[i] + invm[j]
                if isum > 0.0:
                    meff = 1.0 / isum
                    vx, vy, vz = relative_velocity(vel, omg, i, j, li, lj, nx, ny, nz)
                    vn = vx * nx + vy * ny + vz * nz
                    cn = 2.0 * zeta * math.sqrt(kn * area * meff)
                    cs = 2.0 * zeta * math.sqrt(ks * area * meff)
                    fx -= cn * vn * nx + cs * (vx - vn * nx)
                    fy -= cn * vn * ny + cs * (vy - vn * ny)
                    fz -= cn * vn * nz + cs * (vz - vn * nz)
            # -F on i and F on j at c, with the moments -M on i and M on j: the torque
            # on i is (li n) x (-F) - M, on j (-lj n) x F + M = lj n x (-F) + M
            force[t, i, 0] -= fx
            force[t, i, 1] -= fy
            force[t, i, 2] -= fz
            force[t, j, 0] += fx
            force[t, j, 1] += fy
            force[t, j, 2] += fz
            cx = fma(nz, fy, -ny * fz)
            cy = fma(nx, fz, -nz * fx)
            cz = fma(ny, fx, -nx * fy)
            torque[t, i, 0] += fma(li, cx, -mx)
            torque[t, i, 1] += fma(li, cy, -my)
            torque[t, i, 2] += fma(li, cz, -mz)
            torque[t, j, 0] += fma(lj, cx, mx)
            torque[t, j, 1] += fma(lj, cy, my)
            torque[t, j, 2] += fma(lj, cz, mz)
            fsum += math.sqrt(dot3(fx, fy, fz, fx, fy, fz))
            nact += 1.0
        stats[t, STAT_FORCE_SUM] += fsum
        stats[t, STAT_ACTIVE] += nact


@jit
def pair_forces(contacts, particles, table, model_of, model_id, out):
    """Bond force on i of each intact bond into ``out[k]`` [N]: ``-F`` of the last update
    plus the dashpot at the current velocities; history is not changed.  Used for
    snapshots and micro analysis, not in the stepping loop."""
    pi_ = contacts.pair_i
    pj_ = contacts.pair_j
    hist = contacts.hist
    pos = particles.position
    vel = particles.velocity
    omg = particles.angular_velocity
    rad = particles.radius
    grp = particles.group
    invm = particles.inv_mass
    for k in range(out.shape[0]):
        i = pi_[k]
        j = pj_[k]
        gi = grp[i]
        gj = grp[j]
        if model_of[gi, gj] != model_id or hist[k, H_BROKEN] != 0.0:
            continue
        fx = hist[k, H_F]
        fy = hist[k, H_F + 1]
        fz = hist[k, H_F + 2]
        row = table[gi, gj]
        zeta = row[C_ZETA]
        isum = invm[i] + invm[j]
        if zeta > 0.0 and isum > 0.0:
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            dz = pos[j, 2] - pos[i, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > 0.0:
                nx = dx / d
                ny = dy / d
                nz = dz / d
                ri = rad[i]
                rj = rad[j]
                li = 0.5 * (d + ri - rj)
                rb = _bond_radius(row[C_RADIUS], row[C_MULT], ri, rj)
                area = math.pi * rb * rb
                meff = 1.0 / isum
                vx, vy, vz = relative_velocity(vel, omg, i, j, li, d - li, nx, ny, nz)
                vn = vx * nx + vy * ny + vz * nz
                cn = 2.0 * zeta * math.sqrt(row[C_KN] * area * meff)
                cs = 2.0 * zeta * math.sqrt(row[C_KS] * area * meff)
                fx -= cn * vn * nx + cs * (vx - vn * nx)
                fy -= cn * vn * ny + cs * (vy - vn * ny)
                fz -= cn * vn * nz + cs * (vz - vn * nz)
        out[k, 0] = -fx
        out[k, 1] = -fy
        out[k, 2] = -fz


def row_damping_ratio(row: np.ndarray) -> float:
    """zeta of the bond's viscous damping (for the core's critical time step)."""
    return float(row[C_ZETA])


def elastic_energy(pairs: np.ndarray, hist: np.ndarray, row: np.ndarray,
                   radius: np.ndarray) -> float:
    """Elastic energy stored in a bond set [J], from each bond's force and moment (the
    energy of the module doc): ``F_n^2/(2 A kn) + |F_s|^2/(2 A kt) + M_t^2/(2 J kt) +
    |M_b|^2/(2 I kn)``; broken bonds and bonds never updated hold none.  Used by the
    core's energy monitor (called rarely, NumPy)."""
    if len(pairs) == 0:
        return 0.0
    live = (hist[:, H_BROKEN] == 0.0) & np.any(hist[:, H_N:H_N + 3] != 0.0, axis=1)
    if not np.any(live):
        return 0.0
    h = hist[live]
    ri, rj = radius[pairs[live, 0]], radius[pairs[live, 1]]
    rb = row[C_RADIUS] if row[C_RADIUS] > 0.0 else row[C_MULT] * np.minimum(ri, rj)
    area = math.pi * rb * rb
    i2 = 0.25 * area * rb * rb
    n = h[:, H_N:H_N + 3]
    f, m = h[:, H_F:H_F + 3], h[:, H_M:H_M + 3]
    fn = np.einsum("ij,ij->i", f, n)
    mt = np.einsum("ij,ij->i", m, n)
    fs2 = np.maximum(np.einsum("ij,ij->i", f, f) - fn * fn, 0.0)
    mb2 = np.maximum(np.einsum("ij,ij->i", m, m) - mt * mt, 0.0)
    kn, kt = row[C_KN], row[C_KS]
    return float(np.sum(fn * fn / (2 * area * kn) + fs2 / (2 * area * kt)
                        + mt * mt / (4 * i2 * kt) + mb2 / (2 * i2 * kn)))


class ParallelBond:
    """Plugin object registered under ``parallel_bond`` (entry point group
    ``dem_core.contact_models``); used through ``Simulation.add_bonds``."""

    name = "parallel_bond"
    role = "bond"  # used through Simulation.add_bonds, never as a 'contacts' entry
    example = {"normal_stiffness": 1.0e9, "shear_stiffness": 5.0e8}  # a tiny scene's bond
    Params = Params
    history_width = HISTORY_WIDTH
    n_coefficients = N_COEFFICIENTS
    pack = staticmethod(pack)
    stiffness = staticmethod(stiffness)
    pair_kernel = pair_kernel
    wall_kernel = None
    pair_forces = pair_forces
    elastic_energy = staticmethod(elastic_energy)
    damping_ratio = staticmethod(row_damping_ratio)
