"""Views handed to contact-model kernels, and inline helpers for writing them.

A contact-model plugin supplies two jitted kernels with these fixed signatures::

    pair_kernel(contacts: PairView, particles: ParticleView, table, model_of, model_id,
                dt, out: ForceOutput)
    wall_kernel(contacts: WallPairView, particles: ParticleView, walls: WallView, table,
                model_of, model_id, dt, out: ForceOutput)

``table[g1, g2, :]`` is the plugin's own coefficient row for the group pair (packed once at
set-up); ``model_of[g1, g2] == model_id`` says the pair is this model's.  A kernel loops
over ``chunks`` (one contiguous chunk of pairs per thread, ``numba.prange``), writes into
the thread's own rows of the output buffers (``out.force[t]``, ``out.torque[t]``,
``out.wall_force[t]``, and ``out.wall_stiffness[t, w, :]`` = (sum of normal stiffness
[N/m], sum of normal force pressing the wall [N]) for servo control), and adds its
statistics to ``out.stats[t]`` (see ``STAT_*``).
A kernel writes only to the particles of the pairs it is given (the core reads thread
``t``'s buffer only over the index range of thread ``t``'s pairs).  Bonded pairs
(persistent lists) use :class:`PairView` too.

Unpack every field you use into a local variable *before* the ``prange`` loop: numba
(0.6x) silently drops writes made through a namedtuple attribute inside a parallel loop
(``tests/test_kernels.py::test_namedtuple_prange_pitfall`` guards the workaround).  The helpers below give the
shared kinematics so that a law is its force law plus a short loop;
:mod:`dem_plugins.contact.linear_elastic` is the worked example, and
:mod:`dem_plugins.contact.hertz_mindlin` a second one:

* geometry and kinematics: :func:`sphere_pair` (or ``dem_core.kernels.walls.wall_gap``),
  :func:`relative_velocity` / :func:`wall_relative_velocity`;
* tangential history: :func:`tangential_spring`, then :func:`coulomb_spring`;
* writing the results: :func:`add_pair_force` / :func:`add_wall_force`,
  :func:`add_wall_stiffness` (a law that calls it declares ``provides_wall_stiffness``),
  :func:`clear_history` when a contact ends;
* statistics: ``acc = NO_STATS`` per thread, :func:`count_contact` per contact,
  :func:`add_stats` once per thread.
"""

from __future__ import annotations

import math
from collections import namedtuple

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from dem_core.config import jit

#: index of the statistics columns in ``ForceOutput.stats[t, :]``
STAT_FORCE_SUM = 0  # sum of |contact force| [N]
STAT_ACTIVE = 1  # number of force-carrying contacts
STAT_MAX_OVERLAP = 2  # max overlap / smaller radius [-]
STAT_SLIDING = 3  # number of contacts at the Coulomb limit
N_CONTACT_STATS = 4
#: energy columns, present only while the simulation accounts energy (``stats.shape[1]`` is
#: then ``N_CONTACT_STATS_ENERGY``): friction and dashpot dissipation of this step, and the
#: strain energy stored now [J] (see :func:`count_energy`)
STAT_FRICTION, STAT_DASHPOT, STAT_STRAIN = 4, 5, 6
N_CONTACT_STATS_ENERGY = 7

PairView = namedtuple("PairView", ["pair_i", "pair_j", "hist", "chunks"])
WallPairView = namedtuple("WallPairView", ["wall", "particle", "hist", "chunks"])
ParticleView = namedtuple(
    "ParticleView", ["position", "velocity", "angular_velocity", "radius", "group", "inv_mass"])
WallView = namedtuple(
    "WallView", ["kind", "point", "axis", "radius", "extent", "velocity", "radius_rate", "group"])
ForceOutput = namedtuple(
    "ForceOutput", ["force", "torque", "wall_force", "wall_stiffness", "stats"])


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (IEEE 754 fused multiply-add, LLVM's ``llvm.fma``) [any
    unit].  The core compiles without fastmath, so the compiler never fuses on its own;
    a kernel asks for it where it wants it.  Unlike contraction by the compiler the result
    is exactly defined: the same bits whether the kernel was compiled now or loaded from
    the cache.  Used in the hot bond kernel, where it saves a tenth of the time."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@jit(inline="always")
def dot3(ax, ay, az, bx, by, bz):
    """``a . b`` with two fused multiply-adds."""
    return fma(ax, bx, fma(ay, by, az * bz))


@jit(inline="always")
def sphere_pair(position, radius, i, j):
    """Overlap of spheres i, j.  Returns (overlap [m], nx, ny, nz) with n the unit normal
    from i to j; overlap <= 0 means no contact."""
    dx = position[j, 0] - position[i, 0]
    dy = position[j, 1] - position[i, 1]
    dz = position[j, 2] - position[i, 2]
    rs = radius[i] + radius[j]
    d2 = dx * dx + dy * dy + dz * dz
    if d2 >= rs * rs:
        return -1.0, 0.0, 0.0, 0.0
    inv = 1.0 / math.sqrt(d2)
    return rs - d2 * inv, dx * inv, dy * inv, dz * inv


@jit(inline="always")
def relative_velocity(velocity, angular_velocity, i, j, li, lj, nx, ny, nz):
    """Velocity of j's surface relative to i's at the contact point [m/s].

    li, lj: distances from the centres of i and j to the contact point along n (i to j).
    """
    # surface velocity of i at c = x_i + li n ; of j at c = x_j - lj n
    wix = angular_velocity[i, 0]
    wiy = angular_velocity[i, 1]
    wiz = angular_velocity[i, 2]
    wjx = angular_velocity[j, 0]
    wjy = angular_velocity[j, 1]
    wjz = angular_velocity[j, 2]
    # -(li w_i + lj w_j) x n: the surface velocities of both spheres, one cross product
    ax = li * wix + lj * wjx
    ay = li * wiy + lj * wjy
    az = li * wiz + lj * wjz
    sx = -(ay * nz - az * ny)
    sy = -(az * nx - ax * nz)
    sz = -(ax * ny - ay * nx)
    return (velocity[j, 0] - velocity[i, 0] + sx,
            velocity[j, 1] - velocity[i, 1] + sy,
            velocity[j, 2] - velocity[i, 2] + sz)


@jit(inline="always")
def tangential_spring(h0, h1, h2, nx, ny, nz, vtx, vty, vtz, dt):
    """Incremental tangential displacement: the old spring is turned into the current
    tangent plane (projected, then rescaled to its old magnitude) and advanced by
    ``vt dt``.  Returns the new vector.

    The rescale factor ``1/sqrt(1 - x)``, ``x = (h.n)^2/|h|^2``, is taken to third order
    (x is the squared sine of the plane's rotation in one step, ~1e-8), which keeps the
    divisions and square roots off the critical path of the contact loop.
    """
    mag2 = h0 * h0 + h1 * h1 + h2 * h2
    if mag2 > 0.0:
        inv_mag2 = 1.0 / mag2
        hn = h0 * nx + h1 * ny + h2 * nz
        x = hn * hn * inv_mag2
        if x < 0.01:
            s = 1.0 + x * (0.5 + 0.375 * x)
        else:
            s = 1.0 / math.sqrt(max(1.0 - x, 1e-300)) if x < 1.0 else 0.0
        h0 = (h0 - hn * nx) * s
        h1 = (h1 - hn * ny) * s
        h2 = (h2 - hn * nz) * s
    return h0 + vtx * dt, h1 + vty * dt, h2 + vtz * dt


@jit(inline="always")
def add_pair_force(force, torque, t, i, j, fx, fy, fz, li, lj, nx, ny, nz):
    """Apply force f on i and -f on j at the contact point, with their moments
    (``force``/``torque``: the (threads, n, 3) buffers)."""
    force[t, i, 0] += fx
    force[t, i, 1] += fy
    force[t, i, 2] += fz
    force[t, j, 0] -= fx
    force[t, j, 1] -= fy
    force[t, j, 2] -= fz
    # (li n) x f on i ; (-lj n) x (-f) = lj n x f on j
    cx = ny * fz - nz * fy
    cy = nz * fx - nx * fz
    cz = nx * fy - ny * fx
    torque[t, i, 0] += li * cx
    torque[t, i, 1] += li * cy
    torque[t, i, 2] += li * cz
    torque[t, j, 0] += lj * cx
    torque[t, j, 1] += lj * cy
    torque[t, j, 2] += lj * cz


@jit(inline="always")
def wall_relative_velocity(velocity, angular_velocity, i, li, wall_velocity, radius_rate, w,
                           nx, ny, nz):
    """Velocity of wall w's surface relative to particle i's surface at the contact point
    [m/s]: the wall's translation plus a cylinder's radial rate along n, minus the particle's
    centre velocity and its spin's ``w x (li n)``.  n: unit normal from the particle centre
    towards the wall; li: distance from the centre to the contact point [m]."""
    rr = radius_rate[w]
    sx = wall_velocity[w, 0] + rr * nx
    sy = wall_velocity[w, 1] + rr * ny
    sz = wall_velocity[w, 2] + rr * nz
    ux = velocity[i, 0] + li * (angular_velocity[i, 1] * nz - angular_velocity[i, 2] * ny)
    uy = velocity[i, 1] + li * (angular_velocity[i, 2] * nx - angular_velocity[i, 0] * nz)
    uz = velocity[i, 2] + li * (angular_velocity[i, 0] * ny - angular_velocity[i, 1] * nx)
    return sx - ux, sy - uy, sz - uz


@jit(inline="always")
def add_wall_force(force, torque, wall_force, t, i, w, fx, fy, fz, li, nx, ny, nz):
    """Apply force f [N] on particle i at its contact point ``x_i + li n`` with wall w (and
    its moment), and -f to the wall's resultant (``wall_force``: (threads, walls, 3))."""
    force[t, i, 0] += fx
    force[t, i, 1] += fy
    force[t, i, 2] += fz
    torque[t, i, 0] += li * (ny * fz - nz * fy)
    torque[t, i, 1] += li * (nz * fx - nx * fz)
    torque[t, i, 2] += li * (nx * fy - ny * fx)
    wall_force[t, w, 0] -= fx
    wall_force[t, w, 1] -= fy
    wall_force[t, w, 2] -= fz


@jit(inline="always")
def add_wall_stiffness(wall_stiffness, t, w, kn, fx, fy, fz, nx, ny, nz):
    """Servo data of one wall contact: its normal stiffness kn [N/m] and the normal force
    [N] with which it presses wall w (f: force on the particle, n: particle to wall)."""
    wall_stiffness[t, w, 0] += kn
    wall_stiffness[t, w, 1] -= fx * nx + fy * ny + fz * nz


@jit(inline="always")
def clear_history(hist, k, width):
    """Forget contact k's history (the first ``width`` values): the contact has ended."""
    for h in range(width):
        hist[k, h] = 0.0


@jit(inline="always")
def coulomb_spring(h0, h1, h2, ks, fmax):
    """Tangential spring force ``ks h`` [N] capped at ``fmax`` [N] (Coulomb); at the cap the
    spring is shortened to match.  Returns (ftx, fty, ftz, h0, h1, h2, sliding)."""
    ftx = ks * h0
    fty = ks * h1
    ftz = ks * h2
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    sliding = False
    if ft2 > fmax * fmax:
        sliding = True
        if ft2 > 0.0:
            s = fmax / math.sqrt(ft2)
            ftx *= s
            fty *= s
            ftz *= s
            if ks > 0.0:
                h0, h1, h2 = ftx / ks, fty / ks, ftz / ks
    return ftx, fty, ftz, h0, h1, h2, sliding


#: a thread's statistics before its first contact (see :func:`count_contact`)
NO_STATS = (0.0, 0.0, 0.0, 0.0)


@jit(inline="always")
def count_contact(acc, fx, fy, fz, rel, sliding):
    """A thread's running statistics ``acc`` = (sum of |f| [N], force-carrying contacts,
    largest overlap / radius [-], sliding contacts) with one more contact of force f [N],
    relative overlap ``rel`` and sliding flag.  Start from :data:`NO_STATS`."""
    fsum, nact, maxov, nslide = acc
    fsum += math.sqrt(fx * fx + fy * fy + fz * fz)
    nact += 1.0
    if rel > maxov:
        maxov = rel
    if sliding:
        nslide += 1.0
    return fsum, nact, maxov, nslide


@jit(inline="always")
def add_stats(stats, t, acc):
    """Add a thread's running statistics (:func:`count_contact`) to ``stats[t]``."""
    stats[t, STAT_FORCE_SUM] += acc[0]
    stats[t, STAT_ACTIVE] += acc[1]
    stats[t, STAT_MAX_OVERLAP] = max(stats[t, STAT_MAX_OVERLAP], acc[2])
    stats[t, STAT_SLIDING] += acc[3]


#: a thread's energy sums before its first contact (see :func:`count_energy`)
NO_ENERGY = (0.0, 0.0, 0.0)


@jit(inline="always")
def slip_work(t0, t1, t2, h0, h1, h2, vtx, vty, vtz, kt, dt):
    """Energy [J] a tangential spring of stiffness kt [N/m] lost to friction in one step:
    the trial spring ``t`` (the old one turned into the tangent plane plus ``vt dt``) was cut
    back to ``h`` [m].  The spring's force, by the trapezoidal rule between the old spring
    and the new, times the slip ``t - h``: ``kt (t - vt dt + h) . (t - h) / 2`` (0 while the
    contact sticks; in steady sliding ``mu F_n`` times the slip)."""
    sx, sy, sz = t0 - h0, t1 - h1, t2 - h2
    return 0.5 * kt * ((t0 - vtx * dt + h0) * sx + (t1 - vty * dt + h1) * sy + (t2 - vtz * dt + h2) * sz)


@jit(inline="always")
def count_energy(eacc, fn, fn_elastic, fd_before, vn, normal_strain, ft2, kt, friction,
                 tangential_dashpot, dt):
    """A thread's energy sums ``eacc`` = (friction [J], dashpot [J], strain [J]) with one
    more contact, for a law of a normal spring and dashpot and a Coulomb-capped tangential
    spring (call it only when ``stats.shape[1] == N_CONTACT_STATS_ENERGY``):

    * dashpot: the normal dashpot force ``F_n - F_n,elastic`` now and ``fd_before`` [N] of the
      step before (0 for a new contact; the law keeps it in its history) by the trapezoidal
      rule over this step's approach ``-v_n dt`` (v_n < 0 approaching), the rule under which
      the elastic spring's work is its energy change exactly (a one-sided rule is off by
      about ``zeta omega dt (1 - e^2)`` of the impact's energy); with a dashpot without
      tension the clamped force releases the spring's energy here; plus the tangential
      dashpot's ``tangential_dashpot`` [J] of this step;
    * friction: ``friction`` [J], the slip's work of this step (:func:`slip_work`);
    * strain: ``normal_strain`` [J] (the law's normal spring energy) plus ``|F_t|^2 / 2 k_t``
      (``ft2`` = |F_t|^2 of the tangential spring, k_t [N/m])."""
    fr, dp, se = eacc
    dp += 0.5 * ((fn - fn_elastic) + fd_before) * (-vn) * dt + tangential_dashpot
    if kt > 0.0:
        se += 0.5 * ft2 / kt
    return fr + friction, dp, se + normal_strain


@jit(inline="always")
def add_energy(stats, t, eacc):
    """Add a thread's energy sums (:func:`count_energy`) to ``stats[t]``."""
    stats[t, STAT_FRICTION] += eacc[0]
    stats[t, STAT_DASHPOT] += eacc[1]
    stats[t, STAT_STRAIN] += eacc[2]
