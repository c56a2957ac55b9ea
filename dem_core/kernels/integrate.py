"""Body integration: force reduction, gravity, local damping, leapfrog, constraints.

One fused pass over bodies per step (no per-step allocation):

1. sum the per-thread particle force/torque buffers of the body's pebbles (lever arms
   added for clumps) and zero them for the next step.  Thread ``t``'s buffer is read
   only for particles in ``[buf_lo[t], buf_hi[t])``, the index range its contact chunks
   can touch (set at each neighbour build), so 2 threads do not double the traffic;
2. add gravity ``m g``; sum |net force| for the unbalanced-force ratio, and store the net
   force and moment in ``body_force``/``body_torque`` when ``record_forces`` is set;
3. Cundall local damping on each component of force and moment:
   ``F_k <- F_k - alpha |F_k| sign(v_k)`` (PFC's "local damping");
4. leapfrog (central difference, second order): ``v(t+dt/2) = v(t-dt/2) + dt F/m``,
   ``x(t+dt) = x(t) + dt v(t+dt/2)``; rotation integrates the world-frame angular
   momentum ``L += dt M`` and derives ``omega = R I^-1 R^T L`` (with a midpoint iteration
   for anisotropic bodies), so torque-free motion conserves ``L`` exactly;
5. constrained degrees of freedom take their prescribed (or wall) velocity;
6. pebbles are placed from the body (``x_p = x_b + R(q) offset``) and their displacement
   since the last neighbour-list build is tracked.

Per-thread statistics (``stats[t, :]``): 0 sum |F_net| over free bodies [N], 1 number of
free bodies, 2 max squared pebble displacement since the reference [m^2], 3 max
(|v| dt / radius), 4 number of bodies with a non-finite state.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from dem_core.config import jit, pjit
from dem_core.kernels.rotation import quat_advance, quat_rotate, world_inertia_solve

N_BODY_STATS = 5
#: the energy account's per-thread sums of the integrators, (threads, N_BODY_ENERGY): the two
#: halves of this step's work of gravity, of the dissipation by local damping (>= 0) and of
#: the work of the constraints (fixed, prescribed, attached bodies) [J] (see :func:`_work`),
#: and the kinetic energy at the step's time [J]
N_BODY_ENERGY = 7  # columns of the integrators' energy sums: the halves (a, b) of gravity,
#: damping and constraints, and the kinetic energy


@jit(inline="always")
def _damp(f, v, alpha):
    if v > 0.0:
        return f - alpha * abs(f)
    if v < 0.0:
        return f + alpha * abs(f)
    return f


@jit(inline="always")
def _damped(fx, fy, fz, mx, my, mz, vx, vy, vz, wx, wy, wz, alpha):
    """Local damping of a body's force and moment (no-op for alpha = 0)."""
    if alpha > 0.0:
        fx = _damp(fx, vx, alpha)
        fy = _damp(fy, vy, alpha)
        fz = _damp(fz, vz, alpha)
        mx = _damp(mx, wx, alpha)
        my = _damp(my, wy, alpha)
        mz = _damp(mz, wz, alpha)
    return fx, fy, fz, mx, my, mz


@jit(inline="always")
def _constrain_translation(dof, b, vx, vy, vz, attached_wall, wall_velocity, prescribed_velocity):
    """Fixed translational dofs take the attached wall's or the prescribed velocity."""
    if dof & 0b111:
        w = attached_wall[b]
        if w >= 0:
            cx = wall_velocity[w, 0]
            cy = wall_velocity[w, 1]
            cz = wall_velocity[w, 2]
        else:
            cx = prescribed_velocity[b, 0]
            cy = prescribed_velocity[b, 1]
            cz = prescribed_velocity[b, 2]
        if dof & 0b001:
            vx = cx
        if dof & 0b010:
            vy = cy
        if dof & 0b100:
            vz = cz
    return vx, vy, vz


@jit(inline="always")
def _constrain_rotation(dof, b, wx, wy, wz, prescribed_angular_velocity):
    """Fixed rotational dofs take the prescribed angular velocity."""
    if dof & 0b001000:
        wx = prescribed_angular_velocity[b, 0]
    if dof & 0b010000:
        wy = prescribed_angular_velocity[b, 1]
    if dof & 0b100000:
        wz = prescribed_angular_velocity[b, 2]
    return wx, wy, wz


@jit(inline="always")
def _net_force(b, m, gx, gy, gz, fx, fy, fz, mx, my, mz, record, body_force, body_torque):
    """Add gravity to the contact force; keep force and moment when recording."""
    fx += m * gx
    fy += m * gy
    fz += m * gz
    if record:
        body_force[b, 0] = fx
        body_force[b, 1] = fy
        body_force[b, 2] = fz
        body_torque[b, 0] = mx
        body_torque[b, 1] = my
        body_torque[b, 2] = mz
    return fx, fy, fz


@jit(inline="always")
def _work(acc, m, gx, gy, gz, dt, u, f, v0, vfree, v1, um, mm, w0, lfree, l1, w1):
    """``acc`` plus one body's share of the energy account in this step [J] (nothing for a
    body of infinite mass): the halves ``(a, b)`` of
    the work of gravity, of the energy local damping dissipates (>= 0) and of the work of
    the constraints, and its kinetic energy
    at the step's time, ``K = m v0 . v1 / 2 + w0 . L1 / 2`` (``v0``, ``v1`` the old and new
    half-step velocities, ``w0``, ``w1`` angular; ``u``/``um`` the force and moment before
    damping, ``f``/``mm`` after, ``vfree``/``lfree`` before the constraints set theirs).
    A force F of this step gives ``a = F . v0 dt / 2`` and ``b = F . v1 dt / 2``: this
    step's ``a`` plus the last step's ``b`` is the trapezoidal rule ``(F_n + F_(n-1)) / 2 .
    v0 dt`` over the last displacement, under which the change of K is the work of every
    force exactly (and, with the strain energy at the step's positions, a linear spring
    conserves K plus its energy exactly) (tuples of 3)."""
    gv0 = gx * v0[0] + gy * v0[1] + gz * v0[2]
    gv1 = gx * v1[0] + gy * v1[1] + gz * v1[2]
    dx, dy, dz = f[0] - u[0], f[1] - u[1], f[2] - u[2]
    mx, my, mz = mm[0] - um[0], mm[1] - um[1], mm[2] - um[2]
    jx, jy, jz = m * (v1[0] - vfree[0]), m * (v1[1] - vfree[1]), m * (v1[2] - vfree[2])
    kx, ky, kz = l1[0] - lfree[0], l1[1] - lfree[1], l1[2] - lfree[2]
    h = 0.5 * dt
    if not math.isfinite(m):
        return acc
    e = (h * m * gv0, h * m * gv1,
            -h * (dx * v0[0] + dy * v0[1] + dz * v0[2] + mx * w0[0] + my * w0[1] + mz * w0[2]),
            -h * (dx * v1[0] + dy * v1[1] + dz * v1[2] + mx * w1[0] + my * w1[1] + mz * w1[2]),
            0.5 * (jx * v0[0] + jy * v0[1] + jz * v0[2] + kx * w0[0] + ky * w0[1] + kz * w0[2]),
            0.5 * (jx * v1[0] + jy * v1[1] + jz * v1[2] + kx * w1[0] + ky * w1[1] + kz * w1[2]),
            0.5 * (m * (v0[0] * v1[0] + v0[1] * v1[1] + v0[2] * v1[2])
                   + w0[0] * l1[0] + w0[1] * l1[1] + w0[2] * l1[2]))
    return (acc[0] + e[0], acc[1] + e[1], acc[2] + e[2], acc[3] + e[3], acc[4] + e[4],
            acc[5] + e[5], acc[6] + e[6])


@pjit
def integrate_bodies(
    dt, gravity, alpha, chunks,
    body_start, body_position, body_velocity, body_angular_momentum, body_angular_velocity,
    body_orientation, body_mass, body_inertia, fixed_dof, prescribed_velocity,
    prescribed_angular_velocity, attached_wall, wall_velocity, body_force, body_torque,
    offset, radius, position, velocity, angular_velocity, reference_position,
    force_buf, torque_buf, buf_lo, buf_hi, stats, record_forces, energy=None,
):
    """Advance every body by one time step ``dt`` [s] (see module docstring).  ``energy``:
    None, or the (threads, 7) sums of the energy account (:func:`_work`) this step writes
    (a separate compilation: a scene without the account runs none of its code)."""
    n_threads = force_buf.shape[0]
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for t in numba.prange(chunks.shape[0] - 1):
        s_unbal = 0.0
        n_free = 0.0
        max_d2 = 0.0
        max_step = 0.0
        n_bad = 0.0
        acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the energy account's sums (see _work)
        for b in range(chunks[t], chunks[t + 1]):
            p0 = body_start[b]
            p1 = body_start[b + 1]
            bx = body_position[b, 0]
            by = body_position[b, 1]
            bz = body_position[b, 2]
            fx = 0.0
            fy = 0.0
            fz = 0.0
            mx = 0.0
            my = 0.0
            mz = 0.0
            for p in range(p0, p1):
                pfx = 0.0
                pfy = 0.0
                pfz = 0.0
                for tt in range(n_threads):
                    if p < buf_lo[tt] or p >= buf_hi[tt]:
                        continue
                    pfx += force_buf[tt, p, 0]
                    pfy += force_buf[tt, p, 1]
                    pfz += force_buf[tt, p, 2]
                    mx += torque_buf[tt, p, 0]
                    my += torque_buf[tt, p, 1]
                    mz += torque_buf[tt, p, 2]
                    force_buf[tt, p, 0] = 0.0
                    force_buf[tt, p, 1] = 0.0
                    force_buf[tt, p, 2] = 0.0
                    torque_buf[tt, p, 0] = 0.0
                    torque_buf[tt, p, 1] = 0.0
                    torque_buf[tt, p, 2] = 0.0
                if p1 - p0 > 1:
                    ax = position[p, 0] - bx
                    ay = position[p, 1] - by
                    az = position[p, 2] - bz
                    mx += ay * pfz - az * pfy
                    my += az * pfx - ax * pfz
                    mz += ax * pfy - ay * pfx
                fx += pfx
                fy += pfy
                fz += pfz
            m = body_mass[b]
            fx, fy, fz = _net_force(b, m, gx, gy, gz, fx, fy, fz, mx, my, mz, record_forces,
                                    body_force, body_torque)
            dof = fixed_dof[b]
            if dof == 0:
                s_unbal += math.sqrt(fx * fx + fy * fy + fz * fz)
                n_free += 1.0
            vx = body_velocity[b, 0]
            vy = body_velocity[b, 1]
            vz = body_velocity[b, 2]
            wx = body_angular_velocity[b, 0]
            wy = body_angular_velocity[b, 1]
            wz = body_angular_velocity[b, 2]
            if energy is not None:  # (flat: numba's parfor analysis trips on tuples of tuples)
                ux, uy, uz, umx, umy, umz = fx, fy, fz, mx, my, mz
                v0x, v0y, v0z, w0x, w0y, w0z = vx, vy, vz, wx, wy, wz
            fx, fy, fz, mx, my, mz = _damped(fx, fy, fz, mx, my, mz, vx, vy, vz, wx, wy, wz, alpha)
            # --- translation ---
            inv_m = 1.0 / m
            vx, vy, vz = vx + dt * fx * inv_m, vy + dt * fy * inv_m, vz + dt * fz * inv_m
            if energy is not None:
                vfx, vfy, vfz = vx, vy, vz
            vx, vy, vz = _constrain_translation(dof, b, vx, vy, vz, attached_wall, wall_velocity,
                                                prescribed_velocity)
            bx += dt * vx
            by += dt * vy
            bz += dt * vz
            body_velocity[b, 0] = vx
            body_velocity[b, 1] = vy
            body_velocity[b, 2] = vz
            body_position[b, 0] = bx
            body_position[b, 1] = by
            body_position[b, 2] = bz
            # --- rotation ---
            i1 = body_inertia[b, 0]
            i2 = body_inertia[b, 1]
            i3 = body_inertia[b, 2]
            lx = body_angular_momentum[b, 0] + dt * mx
            ly = body_angular_momentum[b, 1] + dt * my
            lz = body_angular_momentum[b, 2] + dt * mz
            qw = body_orientation[b, 0]
            qx = body_orientation[b, 1]
            qy = body_orientation[b, 2]
            qz = body_orientation[b, 3]
            isotropic = i1 == i2 and i2 == i3
            if isotropic:
                wx = lx / i1
                wy = ly / i1
                wz = lz / i1
            else:
                # implicit midpoint: omega from the orientation half a step ahead
                wx, wy, wz = world_inertia_solve(qw, qx, qy, qz, i1, i2, i3, lx, ly, lz)
                for _ in range(3):
                    hw, hx, hy, hz = quat_advance(qw, qx, qy, qz, wx, wy, wz, 0.5 * dt)
                    wx, wy, wz = world_inertia_solve(hw, hx, hy, hz, i1, i2, i3, lx, ly, lz)
            if energy is not None:
                lfx, lfy, lfz = lx, ly, lz
            if dof & 0b111000:
                wx, wy, wz = _constrain_rotation(dof, b, wx, wy, wz, prescribed_angular_velocity)
                if isotropic:
                    lx = i1 * wx
                    ly = i1 * wy
                    lz = i1 * wz
                else:
                    sx, sy, sz = quat_rotate(qw, -qx, -qy, -qz, wx, wy, wz)
                    lx, ly, lz = quat_rotate(qw, qx, qy, qz, sx * i1, sy * i2, sz * i3)
            if energy is not None:  # (pruned at compile time without the account)
                acc = _work(acc, m, gx, gy, gz, dt, (ux, uy, uz), (fx, fy, fz), (v0x, v0y, v0z),
                            (vfx, vfy, vfz), (vx, vy, vz), (umx, umy, umz), (mx, my, mz),
                            (w0x, w0y, w0z), (lfx, lfy, lfz), (lx, ly, lz), (wx, wy, wz))
            body_angular_momentum[b, 0] = lx
            body_angular_momentum[b, 1] = ly
            body_angular_momentum[b, 2] = lz
            body_angular_velocity[b, 0] = wx
            body_angular_velocity[b, 1] = wy
            body_angular_velocity[b, 2] = wz
            qw, qx, qy, qz = quat_advance(qw, qx, qy, qz, wx, wy, wz, dt)
            body_orientation[b, 0] = qw
            body_orientation[b, 1] = qx
            body_orientation[b, 2] = qy
            body_orientation[b, 3] = qz
            # --- pebbles ---
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            for p in range(p0, p1):
                if p1 - p0 > 1:
                    ox, oy, oz = quat_rotate(qw, qx, qy, qz, offset[p, 0], offset[p, 1], offset[p, 2])
                    px = bx + ox
                    py = by + oy
                    pz = bz + oz
                    velocity[p, 0] = vx + wy * oz - wz * oy
                    velocity[p, 1] = vy + wz * ox - wx * oz
                    velocity[p, 2] = vz + wx * oy - wy * ox
                    pspeed = speed + math.sqrt(wx * wx + wy * wy + wz * wz) * math.sqrt(
                        ox * ox + oy * oy + oz * oz)
                else:
                    px = bx
                    py = by
                    pz = bz
                    velocity[p, 0] = vx
                    velocity[p, 1] = vy
                    velocity[p, 2] = vz
                    pspeed = speed
                position[p, 0] = px
                position[p, 1] = py
                position[p, 2] = pz
                angular_velocity[p, 0] = wx
                angular_velocity[p, 1] = wy
                angular_velocity[p, 2] = wz
                dx = px - reference_position[p, 0]
                dy = py - reference_position[p, 1]
                dz = pz - reference_position[p, 2]
                d2 = dx * dx + dy * dy + dz * dz
                if d2 > max_d2:
                    max_d2 = d2
                ratio = pspeed * dt / radius[p]
                if ratio > max_step:
                    max_step = ratio
            if not (math.isfinite(bx + by + bz + vx + vy + vz) and math.isfinite(lx + ly + lz)):
                n_bad += 1.0
                max_d2 = np.inf
        stats[t, 0] = s_unbal
        stats[t, 1] = n_free
        stats[t, 2] = max_d2
        stats[t, 3] = max_step
        stats[t, 4] = n_bad
        if energy is not None:
            for c in range(N_BODY_ENERGY):
                energy[t, c] = acc[c]


@jit
def update_particles(body_start, body_position, body_velocity, body_angular_velocity,
                     body_orientation, offset, position, velocity, angular_velocity):
    """Place pebbles and set their velocities from their bodies (no time advance)."""
    for b in range(body_start.shape[0] - 1):
        q0, q1, q2, q3 = body_orientation[b, 0], body_orientation[b, 1], body_orientation[b, 2], body_orientation[b, 3]
        wx, wy, wz = body_angular_velocity[b, 0], body_angular_velocity[b, 1], body_angular_velocity[b, 2]
        for p in range(body_start[b], body_start[b + 1]):
            ox, oy, oz = quat_rotate(q0, q1, q2, q3, offset[p, 0], offset[p, 1], offset[p, 2])
            position[p, 0] = body_position[b, 0] + ox
            position[p, 1] = body_position[b, 1] + oy
            position[p, 2] = body_position[b, 2] + oz
            velocity[p, 0] = body_velocity[b, 0] + wy * oz - wz * oy
            velocity[p, 1] = body_velocity[b, 1] + wz * ox - wx * oz
            velocity[p, 2] = body_velocity[b, 2] + wx * oy - wy * ox
            angular_velocity[p, 0] = wx
            angular_velocity[p, 1] = wy
            angular_velocity[p, 2] = wz


def even_chunks(n: int, parts: int) -> np.ndarray:
    """Boundaries of ``parts`` contiguous chunks of ``range(n)`` (int64, length parts+1)."""
    return np.linspace(0, n, parts + 1).round().astype(np.int64)


# summary columns written by finish_step
S_UNBALANCED_SUM, S_N_FREE, S_MAX_DISP2, S_MAX_STEP, S_N_BAD = range(5)
S_FORCE_SUM, S_ACTIVE, S_MAX_OVERLAP, S_SLIDING = range(5, 9)
S_WALL_DISP = 9
N_SUMMARY = 10
#: the running energy account (``Simulation.energy_account``) [J]: cumulative dissipation by
#: friction, dashpots and local damping (>= 0), cumulative work done on the particles by
#: gravity, by the constraints and by moving walls, and the contacts' strain energy now
E_FRICTION, E_DASHPOT, E_DAMPING, E_GRAVITY, E_CONSTRAINT, E_WALLS, E_STRAIN = range(7)
E_KINETIC = 7  # the kinetic energy at the last step's time (see _work)
N_ENERGY = 8
#: after the terms: the strain and kinetic energy the account starts with, whether it has,
#: and the second halves of the last step's work of gravity, damping, constraints, walls
E_STRAIN0, E_KINETIC0, E_STARTED, P_PENDING = 8, 9, 10, 11
N_ACCOUNT = 15


@jit
def finish_step(dt, body_stats, contact_stats, wall_force_buf, wall_stiffness_buf,
                wall_force, wall_stiffness, wall_normal_force, wall_point, wall_velocity, wall_radius,
                wall_radius_rate, wall_displacement, summary, energy, body_energy):
    """Reduce per-thread statistics and wall resultants, zero the buffers, move the walls
    by one step of their velocity, and fill ``summary`` (see ``S_*``); with an ``energy``
    account (length ``N_ACCOUNT``, else empty) add this step's terms to it (see ``E_*``)
    from the contacts' statistics and the integrators' ``body_energy``:
    a wall does the work ``-(F_w . v_w + N_w rate_w) dt`` on the particles (F_w the force on
    the wall, N_w the normal force pressing it, rate_w a cylinder's radius rate), taken by
    the trapezoidal rule as the bodies' work (:func:`_work`)."""
    track = energy.shape[0] > 0
    started = track and energy[E_STARTED] != 0.0
    if track:
        for e in range(4):  # the last step's second halves (see _work)
            if started:
                energy[(E_GRAVITY, E_DAMPING, E_CONSTRAINT, E_WALLS)[e]] += energy[P_PENDING + e]
            energy[P_PENDING + e] = 0.0
        energy[E_KINETIC] = 0.0
        for t in range(body_energy.shape[0]):
            for e in range(3):
                if started:
                    energy[(E_GRAVITY, E_DAMPING, E_CONSTRAINT)[e]] += body_energy[t, 2 * e]
                energy[P_PENDING + e] += body_energy[t, 2 * e + 1]
            energy[E_KINETIC] += body_energy[t, 6]
        if contact_stats.shape[1] > 4:
            energy[E_STRAIN] = 0.0
            for t in range(contact_stats.shape[0]):
                if started:  # (the first step's dissipation belongs to the step before)
                    energy[E_FRICTION] += contact_stats[t, 4]
                    energy[E_DASHPOT] += contact_stats[t, 5]
                energy[E_STRAIN] += contact_stats[t, 6]
        if not started:  # the energy the account starts with
            energy[E_STRAIN0] = energy[E_STRAIN]
            energy[E_KINETIC0] = energy[E_KINETIC]
            energy[E_STARTED] = 1.0
    for c in range(N_SUMMARY):
        summary[c] = 0.0
    for t in range(body_stats.shape[0]):
        summary[S_UNBALANCED_SUM] += body_stats[t, 0]
        summary[S_N_FREE] += body_stats[t, 1]
        summary[S_MAX_DISP2] = max(summary[S_MAX_DISP2], body_stats[t, 2])
        summary[S_MAX_STEP] = max(summary[S_MAX_STEP], body_stats[t, 3])
        summary[S_N_BAD] += body_stats[t, 4]
    for t in range(contact_stats.shape[0]):
        summary[S_FORCE_SUM] += contact_stats[t, 0]
        summary[S_ACTIVE] += contact_stats[t, 1]
        summary[S_MAX_OVERLAP] = max(summary[S_MAX_OVERLAP], contact_stats[t, 2])
        summary[S_SLIDING] += contact_stats[t, 3]
        for c in range(contact_stats.shape[1]):
            contact_stats[t, c] = 0.0
    for w in range(wall_force.shape[0]):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        k = 0.0
        fn = 0.0
        for t in range(wall_force_buf.shape[0]):
            fx += wall_force_buf[t, w, 0]
            fy += wall_force_buf[t, w, 1]
            fz += wall_force_buf[t, w, 2]
            k += wall_stiffness_buf[t, w, 0]
            fn += wall_stiffness_buf[t, w, 1]
            wall_force_buf[t, w, 0] = 0.0
            wall_force_buf[t, w, 1] = 0.0
            wall_force_buf[t, w, 2] = 0.0
            wall_stiffness_buf[t, w, 0] = 0.0
            wall_stiffness_buf[t, w, 1] = 0.0
        wall_force[w, 0] = fx
        wall_force[w, 1] = fy
        wall_force[w, 2] = fz
        wall_stiffness[w] = k
        wall_normal_force[w] = fn
        vx = wall_velocity[w, 0]
        vy = wall_velocity[w, 1]
        vz = wall_velocity[w, 2]
        rr = wall_radius_rate[w]
        if track:  # the trapezoidal rule, as for the bodies (_work)
            half = -0.5 * dt * (fx * vx + fy * vy + fz * vz + fn * rr)
            if started:
                energy[E_WALLS] += half
            energy[P_PENDING + 3] += half
        wall_point[w, 0] += dt * vx
        wall_point[w, 1] += dt * vy
        wall_point[w, 2] += dt * vz
        wall_radius[w] += dt * rr
        wall_displacement[w] += dt * (math.sqrt(vx * vx + vy * vy + vz * vz) + abs(rr))
        summary[S_WALL_DISP] = max(summary[S_WALL_DISP], wall_displacement[w])


@pjit
def integrate_spheres(
    dt, gravity, alpha, chunks, position, velocity, angular_momentum, angular_velocity,
    orientation, mass, inertia, fixed_dof, prescribed_velocity, prescribed_angular_velocity,
    attached_wall, wall_velocity, body_force, body_torque, radius, reference_position,
    force_buf, torque_buf, buf_lo, buf_hi, stats, record_forces, energy=None,
):
    """:func:`integrate_bodies` for scenes whose bodies are all single spheres (body and
    particle arrays are then the same memory): no pebble placement, no lever arms.
    ``record_forces``: write the net force and moment of each body to ``body_force`` and
    ``body_torque`` (96 bytes of memory traffic per sphere and step; off by default).
    An empty ``orientation`` (no rows) leaves the orientations out: a sphere's does not
    enter its dynamics, only what reads it (snapshots)."""
    n_threads = force_buf.shape[0]
    track_orientation = orientation.shape[0] > 0
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for t in numba.prange(chunks.shape[0] - 1):
        s_unbal = 0.0
        n_free = 0.0
        max_d2 = 0.0
        max_step = 0.0
        n_bad = 0.0
        acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the energy account's sums (see _work)
        for b in range(chunks[t], chunks[t + 1]):
            fx = 0.0
            fy = 0.0
            fz = 0.0
            mx = 0.0
            my = 0.0
            mz = 0.0
            for tt in range(n_threads):
                if b < buf_lo[tt] or b >= buf_hi[tt]:
                    continue
                fx += force_buf[tt, b, 0]
                fy += force_buf[tt, b, 1]
                fz += force_buf[tt, b, 2]
                mx += torque_buf[tt, b, 0]
                my += torque_buf[tt, b, 1]
                mz += torque_buf[tt, b, 2]
                for c in range(3):
                    force_buf[tt, b, c] = 0.0
                    torque_buf[tt, b, c] = 0.0
            m = mass[b]
            fx, fy, fz = _net_force(b, m, gx, gy, gz, fx, fy, fz, mx, my, mz, record_forces,
                                    body_force, body_torque)
            dof = fixed_dof[b]
            if dof == 0:
                s_unbal += math.sqrt(fx * fx + fy * fy + fz * fz)
                n_free += 1.0
            vx = velocity[b, 0]
            vy = velocity[b, 1]
            vz = velocity[b, 2]
            # the old angular velocity is L / I: not read from memory (bandwidth-bound loop)
            inv_i = 1.0 / inertia[b, 0]
            lx = angular_momentum[b, 0]
            ly = angular_momentum[b, 1]
            lz = angular_momentum[b, 2]
            if energy is not None:  # (flat: numba's parfor analysis trips on tuples of tuples)
                ux, uy, uz, umx, umy, umz = fx, fy, fz, mx, my, mz
                v0x, v0y, v0z, w0x, w0y, w0z = vx, vy, vz, lx * inv_i, ly * inv_i, lz * inv_i
            fx, fy, fz, mx, my, mz = _damped(fx, fy, fz, mx, my, mz, vx, vy, vz,
                                             lx * inv_i, ly * inv_i, lz * inv_i, alpha)
            inv_m = 1.0 / m
            vx += dt * fx * inv_m
            vy += dt * fy * inv_m
            vz += dt * fz * inv_m
            lx += dt * mx
            ly += dt * my
            lz += dt * mz
            wx = lx * inv_i
            wy = ly * inv_i
            wz = lz * inv_i
            if energy is not None:
                vfx, vfy, vfz, lfx, lfy, lfz = vx, vy, vz, lx, ly, lz
            if dof != 0:
                vx, vy, vz = _constrain_translation(dof, b, vx, vy, vz, attached_wall,
                                                    wall_velocity, prescribed_velocity)
                if dof & 0b111000:
                    wx, wy, wz = _constrain_rotation(dof, b, wx, wy, wz, prescribed_angular_velocity)
                    lx = wx * inertia[b, 0]
                    ly = wy * inertia[b, 0]
                    lz = wz * inertia[b, 0]
            if energy is not None:  # (pruned at compile time without the account)
                acc = _work(acc, m, gx, gy, gz, dt, (ux, uy, uz), (fx, fy, fz), (v0x, v0y, v0z),
                            (vfx, vfy, vfz), (vx, vy, vz), (umx, umy, umz), (mx, my, mz),
                            (w0x, w0y, w0z), (lfx, lfy, lfz), (lx, ly, lz), (wx, wy, wz))
            px = position[b, 0] + dt * vx
            py = position[b, 1] + dt * vy
            pz = position[b, 2] + dt * vz
            velocity[b, 0] = vx
            velocity[b, 1] = vy
            velocity[b, 2] = vz
            position[b, 0] = px
            position[b, 1] = py
            position[b, 2] = pz
            angular_momentum[b, 0] = lx
            angular_momentum[b, 1] = ly
            angular_momentum[b, 2] = lz
            angular_velocity[b, 0] = wx
            angular_velocity[b, 1] = wy
            angular_velocity[b, 2] = wz
            if track_orientation:
                qw, qx, qy, qz = quat_advance(orientation[b, 0], orientation[b, 1],
                                              orientation[b, 2], orientation[b, 3], wx, wy, wz, dt)
                orientation[b, 0] = qw
                orientation[b, 1] = qx
                orientation[b, 2] = qy
                orientation[b, 3] = qz
            dx = px - reference_position[b, 0]
            dy = py - reference_position[b, 1]
            dz = pz - reference_position[b, 2]
            d2 = dx * dx + dy * dy + dz * dz
            v2 = vx * vx + vy * vy + vz * vz
            rr = radius[b]
            if v2 * (dt * dt) > max_step * max_step * (rr * rr):
                max_step = math.sqrt(v2) * dt / rr
            if d2 > max_d2:
                max_d2 = d2
            if not math.isfinite(px + py + pz + vx + vy + vz + lx + ly + lz):
                n_bad += 1.0
                max_d2 = np.inf
        stats[t, 0] = s_unbal
        stats[t, 1] = n_free
        stats[t, 2] = max_d2
        stats[t, 3] = max_step
        stats[t, 4] = n_bad
        if energy is not None:
            for c in range(N_BODY_ENERGY):
                energy[t, c] = acc[c]


#: the orientation argument of :func:`integrate_spheres` when nothing reads them
NO_ORIENTATION = np.empty((0, 4))


def step_arguments(sim) -> tuple[tuple, tuple]:
    """The arguments after ``dt`` of the integrator the scene uses (:func:`integrate_spheres`
    when every body is one sphere, else :func:`integrate_bodies`) and of :func:`finish_step`,
    for :func:`advance` and the fused steps (:mod:`dem_core.fused`)."""
    st, w = sim.state, sim.walls
    e = sim.body_energy if sim.track_energy else None
    damping, record = float(sim.local_damping), bool(sim.record_body_forces)
    if st.spheres_only:
        q = st.body_orientation if sim.sphere_orientation else NO_ORIENTATION
        integ = (sim.gravity, damping, sim.body_chunks, st.position, st.velocity,
                 st.body_angular_momentum, st.angular_velocity, q, st.body_mass,
                 st.body_inertia, st.fixed_dof, st.prescribed_velocity, st.prescribed_angular_velocity,
                 st.attached_wall, w.velocity, st.body_force, st.body_torque, st.radius,
                 st.reference_position, sim.force_buf, sim.torque_buf, sim.buf_lo, sim.buf_hi,
                 sim.body_stats, record, e)
    else:
        integ = (sim.gravity, damping, sim.body_chunks, st.body_start, st.body_position,
                 st.body_velocity, st.body_angular_momentum, st.body_angular_velocity,
                 st.body_orientation, st.body_mass, st.body_inertia, st.fixed_dof,
                 st.prescribed_velocity, st.prescribed_angular_velocity, st.attached_wall,
                 w.velocity, st.body_force, st.body_torque, st.offset, st.radius, st.position,
                 st.velocity, st.angular_velocity, st.reference_position, sim.force_buf,
                 sim.torque_buf, sim.buf_lo, sim.buf_hi, sim.body_stats, record, e)
    fin = (sim.body_stats, sim.contact_stats, w.force_buf, w.stiffness_buf, w.force, w.stiffness,
           w.normal_force, w.point, w.velocity, w.radius, w.radius_rate, w.displacement,
           sim.summary, sim.energy_account, sim.body_energy)
    return integ, fin


#: the index of ``summary`` in :func:`step_arguments`' arguments of finish_step
FINISH_SUMMARY = 12


def advance(sim, dt: float) -> None:
    """Steps 5 and 6 of :meth:`dem_core.simulation.Simulation.step`: integrate the bodies
    and reduce the walls' resultants and the step's statistics into ``sim.summary``."""
    integ, fin = step_arguments(sim)
    kernel = integrate_spheres if sim.state.spheres_only else integrate_bodies
    sim.calls(kernel, kernel, dt, *integ)  # bound kernels (dem_core.config.BoundCalls)
    sim.calls(finish_step, finish_step, dt, *fin)
