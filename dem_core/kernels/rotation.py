"""Quaternion helpers (w, x, y, z convention; body frame -> world frame)."""

from __future__ import annotations

import math

import numpy as np

from dem_core.config import jit


@jit(inline="always")
def quat_rotate(qw, qx, qy, qz, vx, vy, vz):
    """Rotate vector v by unit quaternion q: returns R(q) v."""
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (
        vx + qw * tx + (qy * tz - qz * ty),
        vy + qw * ty + (qz * tx - qx * tz),
        vz + qw * tz + (qx * ty - qy * tx),
    )


@jit(inline="always")
def quat_rotate_inverse(qw, qx, qy, qz, vx, vy, vz):
    """R(q)^T v."""
    return quat_rotate(qw, -qx, -qy, -qz, vx, vy, vz)


@jit(inline="always")
def quat_advance(qw, qx, qy, qz, wx, wy, wz, dt):
    """q <- exp(omega dt / 2) * q for a world-frame angular velocity (exact for constant
    omega), renormalised.  For half-angles below 0.01 rad the sine and cosine are taken
    from their Taylor series (error < 1e-14), which avoids trigonometry per body."""
    w2 = wx * wx + wy * wy + wz * wz
    h2 = 0.25 * w2 * dt * dt  # (half angle)^2
    if h2 == 0.0:
        return qw, qx, qy, qz
    if h2 < 1e-4:
        c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0))
        s = 0.5 * dt * (1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0)))
    else:
        wn = math.sqrt(w2)
        half = 0.5 * wn * dt
        s = math.sin(half) / wn
        c = math.cos(half)
    ax, ay, az = wx * s, wy * s, wz * s
    nw = c * qw - ax * qx - ay * qy - az * qz
    nx = c * qx + ax * qw + ay * qz - az * qy
    ny = c * qy - ax * qz + ay * qw + az * qx
    nz = c * qz + ax * qy - ay * qx + az * qw
    n2 = nw * nw + nx * nx + ny * ny + nz * nz
    # one Newton step towards unit length (|q| drifts only by rounding)
    inv = 1.5 - 0.5 * n2
    return nw * inv, nx * inv, ny * inv, nz * inv


@jit(inline="always")
def world_inertia_solve(qw, qx, qy, qz, i1, i2, i3, lx, ly, lz):
    """omega = R I^-1 R^T L (world frame) for principal moments (i1, i2, i3)."""
    bx, by, bz = quat_rotate_inverse(qw, qx, qy, qz, lx, ly, lz)
    return quat_rotate(qw, qx, qy, qz, bx / i1, by / i2, bz / i3)


@jit
def rotate_many(q, v):
    """R(q_k) v_k for arrays q (n, 4), v (n, 3)."""
    out = np.empty_like(v)
    for k in range(v.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = quat_rotate(
            q[k, 0], q[k, 1], q[k, 2], q[k, 3], v[k, 0], v[k, 1], v[k, 2])
    return out


@jit
def world_inertia_apply_many(q, inertia, omega):
    """L_k = R I_k R^T omega_k."""
    out = np.empty_like(omega)
    for k in range(omega.shape[0]):
        bx, by, bz = quat_rotate_inverse(q[k, 0], q[k, 1], q[k, 2], q[k, 3],
                                         omega[k, 0], omega[k, 1], omega[k, 2])
        out[k, 0], out[k, 1], out[k, 2] = quat_rotate(
            q[k, 0], q[k, 1], q[k, 2], q[k, 3],
            bx * inertia[k, 0], by * inertia[k, 1], bz * inertia[k, 2])
    return out
