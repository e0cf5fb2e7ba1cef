"""Compiled (numba) inner loops of path straightening in C. Private: use facegeo.geometry.curve_space.

Every kernel works on one curve ``(N, 3)`` or one path ``(T + 1, N, 3)``; the batch driver
loops over curve pairs, each pair iterating until its own stopping rule fires (so pairs stop
individually and a converged pair costs nothing more). ``fastmath`` is off: results are
bit-reproducible. Compiled functions are cached on disk (``cache=True``).

Weighted metric (docs/method.md section 7): every kernel takes the per-sample weights ``wt``
(N,) of ``<f, g>_w = (2 pi / N) sum_i w_i f_i . g_i`` and their inverses ``wi = 1 / wt``. The
normal space of C is then spanned by ``b_j / w`` (the w-gradients of the closure constraint
``int v ds = 0``), so the projections onto ``T_v C`` and onto C move a sample in inverse
proportion to its weight. With ``wt = wi = 1`` every operation gives the same floating-point
result as the unweighted formulas (a product or quotient by 1.0 is exact, ``sum_i 1 = N``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from facegeo.core.jit import wait_for_compile

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")

# a warm-up compiling these kernels (facegeo.workflow.jobs.warm_kernels): load them from its cache
wait_for_compile(__file__)

TWO_PI = 2.0 * math.pi

#: stop codes (CurveGeodesic.status)
STOP_GRADIENT = 0      # sum_tau <w, w> / T below tolerance
STOP_ENERGY = 1        # no step size (after halvings) lowers the energy
STOP_MAX_ITER = 2      # iteration cap reached
STOP_PROJECTION = 3    # an interior curve could not be projected onto C (should not happen)


# Copies written as loops: numba compiles an array-to-slice assignment (``a[:, :] = b``) with
# an error path that formats both shapes as strings, which costs about 15 s of compile time
# per array rank; these loops compile in well under a second and copy the same values.
@_jit
def _copy1(dst, src):
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@_jit
def _copy2(dst, src):
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@_jit
def _copy3(dst, src):
    for i in range(dst.shape[0]):
        _copy2(dst[i], src[i])



@_jit
def gram_inverse(v, wi, out):
    """out (3, 3) = ((1/N) sum_i wi_i (I - v_i v_i^T))^-1 for a curve v (N, 3): the inverse
    w-Gram matrix of the normal basis b_j / w (over 2 pi), wi = 1 / w (N,)."""
    n = v.shape[0]
    m00 = m01 = m02 = m11 = m12 = m22 = 0.0
    sw = 0.0
    for i in range(n):
        q = wi[i]
        x = v[i, 0]
        y = v[i, 1]
        z = v[i, 2]
        sw += q
        m00 += q * (x * x)
        m01 += q * (x * y)
        m02 += q * (x * z)
        m11 += q * (y * y)
        m12 += q * (y * z)
        m22 += q * (z * z)
    d = sw / n
    a00 = d - m00 / n
    a11 = d - m11 / n
    a22 = d - m22 / n
    a01 = -m01 / n
    a02 = -m02 / n
    a12 = -m12 / n
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not (abs(det) > 1e-300):
        return False
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[0, 1] = c01 * inv
    out[0, 2] = c02 * inv
    out[1, 0] = c01 * inv
    out[1, 1] = c11 * inv
    out[1, 2] = c12 * inv
    out[2, 0] = c02 * inv
    out[2, 1] = c12 * inv
    out[2, 2] = c22 * inv
    return True


@_jit
def project_tangent_inplace(v, wi, ginv, f):
    """w-orthogonal projection of f (N, 3) onto T_v C in place, given ginv =
    gram_inverse(v, wi): ``f - (f . v) v`` pointwise, then ``f - wi (c - (c . v) v)`` with
    ``c`` chosen so that ``sum_i f_i = 0``."""
    n = v.shape[0]
    s0 = s1 = s2 = 0.0
    for i in range(n):
        d = f[i, 0] * v[i, 0] + f[i, 1] * v[i, 1] + f[i, 2] * v[i, 2]
        f[i, 0] -= d * v[i, 0]
        f[i, 1] -= d * v[i, 1]
        f[i, 2] -= d * v[i, 2]
        s0 += f[i, 0]
        s1 += f[i, 1]
        s2 += f[i, 2]
    s0 /= n
    s1 /= n
    s2 /= n
    c0 = ginv[0, 0] * s0 + ginv[0, 1] * s1 + ginv[0, 2] * s2
    c1 = ginv[1, 0] * s0 + ginv[1, 1] * s1 + ginv[1, 2] * s2
    c2 = ginv[2, 0] * s0 + ginv[2, 1] * s1 + ginv[2, 2] * s2
    for i in range(n):
        d = c0 * v[i, 0] + c1 * v[i, 1] + c2 * v[i, 2]
        q = wi[i]
        f[i, 0] -= q * (c0 - d * v[i, 0])
        f[i, 1] -= q * (c1 - d * v[i, 1])
        f[i, 2] -= q * (c2 - d * v[i, 2])


@_jit
def sqnorm(f, wt):
    """<f, f>_w = (2 pi / N) sum_i w_i |f_i|^2."""
    n = f.shape[0]
    acc = 0.0
    for i in range(n):
        acc += wt[i] * (f[i, 0] * f[i, 0] + f[i, 1] * f[i, 1] + f[i, 2] * f[i, 2])
    return acc * (TWO_PI / n)


@_jit
def sphere_transport_inplace(x, v, f):
    """Exact parallel transport on S^2 of f_i (tangent at x_i) to v_i along the great
    circle, sample by sample, in place: ``f - (v . f) / (1 + x . v) (x + v)``."""
    for i in range(f.shape[0]):
        c = x[i, 0] * v[i, 0] + x[i, 1] * v[i, 1] + x[i, 2] * v[i, 2]
        if c > -1.0 + 1e-12:
            k = (v[i, 0] * f[i, 0] + v[i, 1] * f[i, 1] + v[i, 2] * f[i, 2]) / (1.0 + c)
            f[i, 0] -= k * (x[i, 0] + v[i, 0])
            f[i, 1] -= k * (x[i, 1] + v[i, 1])
            f[i, 2] -= k * (x[i, 2] + v[i, 2])


@_jit
def transport_inplace(x, v, wt, wi, ginv, f):
    """Approximate parallel transport of f (N, 3), tangent at the curve x, to T_v C in place:
    exact pointwise transport on S^2 along each sample's great circle from x_i to v_i
    (``f - (v . f) / (1 + x . v) (x + v)``), then projection onto T_v C (given ginv =
    gram_inverse(v, wi)) and rescaling to the w-norm f had."""
    n0 = sqnorm(f, wt)
    sphere_transport_inplace(x, v, f)
    project_tangent_inplace(v, wi, ginv, f)
    n1 = sqnorm(f, wt)
    if n1 > 1e-300:
        scale = math.sqrt(n0 / n1)
    else:
        scale = 0.0
    for i in range(f.shape[0]):
        f[i, 0] *= scale
        f[i, 1] *= scale
        f[i, 2] *= scale


@_jit
def sphere_exp_into(x, u, scale, out):
    """out_i = exp_{x_i}(scale u_i), renormalised; x, u, out (N, 3)."""
    for i in range(x.shape[0]):
        u0 = scale * u[i, 0]
        u1 = scale * u[i, 1]
        u2 = scale * u[i, 2]
        a2 = u0 * u0 + u1 * u1 + u2 * u2
        if a2 < 1e-2:
            # |u| < 0.1: Taylor series of cos and sin(a)/a, exact to rounding (the first
            # omitted terms are below 3e-17)
            c = 1.0 + a2 * (-0.5 + a2 * (1.0 / 24.0 + a2 * (-1.0 / 720.0 + a2 * (
                1.0 / 40320.0 - a2 / 3628800.0))))
            s = 1.0 + a2 * (-1.0 / 6.0 + a2 * (1.0 / 120.0 + a2 * (-1.0 / 5040.0 + a2 * (
                1.0 / 362880.0 - a2 / 39916800.0))))
        else:
            a = math.sqrt(a2)
            c = math.cos(a)
            s = math.sin(a) / a
        y0 = c * x[i, 0] + s * u0
        y1 = c * x[i, 1] + s * u1
        y2 = c * x[i, 2] + s * u2
        r = 1.0 / math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        out[i, 0] = y0 * r
        out[i, 1] = y1 * r
        out[i, 2] = y2 * r


@_jit
def retract_into(x, u, scale, out):
    """out_i = (x_i + scale u_i) / |x_i + scale u_i|: equals exp_{x_i}(scale u_i) up to
    |scale u_i|^3 / 3 radians; used for the tiny Newton steps of the projection onto C."""
    for i in range(x.shape[0]):
        y0 = x[i, 0] + scale * u[i, 0]
        y1 = x[i, 1] + scale * u[i, 1]
        y2 = x[i, 2] + scale * u[i, 2]
        r = 1.0 / math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        out[i, 0] = y0 * r
        out[i, 1] = y1 * r
        out[i, 2] = y2 * r


@_jit
def closure_error(v):
    """|sum_i v_i| / N."""
    n = v.shape[0]
    s0 = s1 = s2 = 0.0
    for i in range(n):
        s0 += v[i, 0]
        s1 += v[i, 1]
        s2 += v[i, 2]
    return math.sqrt(s0 * s0 + s1 * s1 + s2 * s2) / n


@_jit
def project_curve_inplace(v, wi, tol, max_iter, ginv, u, cand):
    """Damped Newton projection of v (N, 3, unit samples) onto C, in place, along the
    w-normal directions ``b_j / w`` (wi = 1 / w).

    ginv (3, 3), u (N, 3), cand (N, 3) are work space. Returns the number of steps, or -1 when
    it stalls or does not reach ``|sum v| / N <= tol`` within `max_iter` steps.
    """
    n = v.shape[0]
    err = closure_error(v)
    for it in range(max_iter):
        if err <= tol:
            return it
        if not gram_inverse(v, wi, ginv):
            return -1
        s0 = s1 = s2 = 0.0
        for i in range(n):
            s0 += v[i, 0]
            s1 += v[i, 1]
            s2 += v[i, 2]
        s0 /= n
        s1 /= n
        s2 /= n
        b0 = -(ginv[0, 0] * s0 + ginv[0, 1] * s1 + ginv[0, 2] * s2)
        b1 = -(ginv[1, 0] * s0 + ginv[1, 1] * s1 + ginv[1, 2] * s2)
        b2 = -(ginv[2, 0] * s0 + ginv[2, 1] * s1 + ginv[2, 2] * s2)
        for i in range(n):
            d = b0 * v[i, 0] + b1 * v[i, 1] + b2 * v[i, 2]
            q = wi[i]
            u[i, 0] = q * (b0 - d * v[i, 0])
            u[i, 1] = q * (b1 - d * v[i, 1])
            u[i, 2] = q * (b2 - d * v[i, 2])
        umax = 0.0
        for i in range(n):
            a2 = u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1] + u[i, 2] * u[i, 2]
            umax = max(umax, a2)
        small = umax < 1e-8  # |u| < 1e-4: the retraction (x + u) / |x + u| equals exp to 1e-13
        alpha = 1.0
        accepted = False
        for _h in range(40):
            if small:
                retract_into(v, u, alpha, cand)
            else:
                sphere_exp_into(v, u, alpha, cand)
            e_new = closure_error(cand)
            if e_new < err:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            return -1
        _copy2(v, cand)
        err = e_new
    if err <= tol:
        return max_iter
    return -1


@_jit
def velocities(path, wt, vel, sq):
    """Discrete velocities and squared speeds of a path (T + 1, N, 3).

    vel[tau] = -T log_{phi_tau}(phi_{tau-1}) pointwise (tau = 1..T; vel[0] untouched), the
    velocity at phi_tau of the great-circle arc from phi_{tau-1}; sq[tau] = ||angle||_w^2
    (weighted L2 over s) of that arc (sq[0] = 0). Returns the energy (T / 2) sum_tau sq[tau].
    """
    t_steps = path.shape[0] - 1
    n = path.shape[1]
    energy = 0.0
    sq[0] = 0.0
    for tau in range(1, t_steps + 1):
        acc = 0.0
        for i in range(n):
            x0 = path[tau, i, 0]
            x1 = path[tau, i, 1]
            x2 = path[tau, i, 2]
            y0 = path[tau - 1, i, 0]
            y1 = path[tau - 1, i, 1]
            y2 = path[tau - 1, i, 2]
            c = x0 * y0 + x1 * y1 + x2 * y2
            d0 = y0 - c * x0
            d1 = y1 - c * x1
            d2 = y2 - c * x2
            s2 = d0 * d0 + d1 * d1 + d2 * d2
            s = math.sqrt(s2)
            if c > 0.0 and s2 < 2.5e-3:
                # s < 0.05: asin series, exact to rounding (omitted terms below 1e-17 s)
                theta = s * (1.0 + s2 * (1.0 / 6.0 + s2 * (3.0 / 40.0 + s2 * (
                    5.0 / 112.0 + s2 * (35.0 / 1152.0 + s2 * (63.0 / 2816.0))))))
            else:
                theta = math.atan2(s, c)
            acc += wt[i] * (theta * theta)
            if s > 1e-300:
                k = -t_steps * theta / s
            else:
                k = 0.0
            vel[tau, i, 0] = k * d0
            vel[tau, i, 1] = k * d1
            vel[tau, i, 2] = k * d2
        sq[tau] = acc * (TWO_PI / n)
        energy += sq[tau]
    return 0.5 * t_steps * energy


@_jit
def path_length(sq):
    acc = 0.0
    for tau in range(1, sq.shape[0]):
        acc += math.sqrt(sq[tau])
    return acc


@_jit
def great_circle_init(v0, v1, wi, path, ptol, piter, ginv, u, cand):
    """Fill path (T + 1, N, 3) with the pointwise great-circle path from v0 to v1, each
    interior curve projected onto C. Antipodal samples (v0_i ~ -v1_i), where the great
    circle is undefined, take the direction of their nearest well-defined neighbours along
    the curve (projected perpendicular to v0_i), or else a rotation about the normal of the
    plane that best fits v0's samples. Returns False if a projection fails."""
    t_steps = path.shape[0] - 1
    n = v0.shape[0]
    theta = np.empty(n)
    dirs = np.zeros((n, 3))
    kind = np.zeros(n, dtype=np.int8)  # 0: well defined, 1: identical, 2: antipodal
    for i in range(n):
        c = v0[i, 0] * v1[i, 0] + v0[i, 1] * v1[i, 1] + v0[i, 2] * v1[i, 2]
        d0 = v1[i, 0] - c * v0[i, 0]
        d1 = v1[i, 1] - c * v0[i, 1]
        d2 = v1[i, 2] - c * v0[i, 2]
        s = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        theta[i] = math.atan2(s, c)
        if (c > 0.0 and s > 1e-300) or s > 1e-7:
            dirs[i, 0] = d0 / s
            dirs[i, 1] = d1 / s
            dirs[i, 2] = d2 / s
        elif c > 0.0:
            kind[i] = 1
            theta[i] = 0.0
        else:
            kind[i] = 2
            theta[i] = math.pi
    n_anti = 0
    for i in range(n):
        if kind[i] == 2:
            n_anti += 1
    if n_anti > 0:
        # fallback axis: eigenvector of the smallest eigenvalue of sum v0 v0^T
        m = np.zeros((3, 3))
        for i in range(n):
            for a in range(3):
                for b in range(3):
                    m[a, b] += v0[i, a] * v0[i, b]
        _w, vecs = np.linalg.eigh(m)
        ax0 = vecs[0, 0]
        ax1 = vecs[1, 0]
        ax2 = vecs[2, 0]
        for i in range(n):
            if kind[i] != 2:
                continue
            e0 = e1 = e2 = 0.0
            for side in (-1, 1):
                for step in range(1, n):
                    j = (i + side * step) % n
                    if kind[j] == 0:
                        wgt = 1.0 / step
                        e0 += wgt * dirs[j, 0]
                        e1 += wgt * dirs[j, 1]
                        e2 += wgt * dirs[j, 2]
                        break
            x0 = v0[i, 0]
            x1 = v0[i, 1]
            x2 = v0[i, 2]
            dd = e0 * x0 + e1 * x1 + e2 * x2
            e0 -= dd * x0
            e1 -= dd * x1
            e2 -= dd * x2
            r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            if r < 1e-3:
                e0 = ax1 * x2 - ax2 * x1
                e1 = ax2 * x0 - ax0 * x2
                e2 = ax0 * x1 - ax1 * x0
                r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                if r < 1e-3:  # x along the axis: any perpendicular
                    if abs(x0) < 0.9:
                        e0, e1, e2 = 0.0, -x2, x1
                    else:
                        e0, e1, e2 = -x2, 0.0, x0
                    r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            dirs[i, 0] = e0 / r
            dirs[i, 1] = e1 / r
            dirs[i, 2] = e2 / r
    _copy2(path[0], v0)
    _copy2(path[t_steps], v1)
    for i in range(n):
        # cos(tau a), sin(tau a) by the rotation recurrence (error ~ tau * 1e-16)
        a = theta[i] / t_steps
        c1 = math.cos(a)
        s1 = math.sin(a)
        c = 1.0
        s = 0.0
        for tau in range(1, t_steps):
            c, s = c * c1 - s * s1, s * c1 + c * s1
            if kind[i] == 1:  # identical samples stay put, bit for bit
                path[tau, i, 0] = v0[i, 0]
                path[tau, i, 1] = v0[i, 1]
                path[tau, i, 2] = v0[i, 2]
                continue
            y0 = c * v0[i, 0] + s * dirs[i, 0]
            y1 = c * v0[i, 1] + s * dirs[i, 1]
            y2 = c * v0[i, 2] + s * dirs[i, 2]
            r = 1.0 / math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
            path[tau, i, 0] = y0 * r
            path[tau, i, 1] = y1 * r
            path[tau, i, 2] = y2 * r
    for tau in range(1, t_steps):
        if project_curve_inplace(path[tau], wi, ptol, piter, ginv, u, cand) < 0:
            return False
    return True


@_jit
def straighten(path, wt, wi, step, momentum, tol, max_iter, max_halvings, ptol, piter,
               energy_out, grad_out, work):
    """Path straightening of one path (T + 1, N, 3) in place (endpoints fixed), under the
    weighted metric of C with weights wt (N,) and wi = 1 / wt.

    The discrete energy is ``(T / 2) sum_tau ||angle||_w^2``; its w-gradient at a sample is
    the jump of the velocity there (the weight multiplies both the differential and the
    metric, so it cancels), w-projected onto ``T C``; the transports keep w-norms.

    energy_out (max_iter + 1,) and grad_out (max_iter + 1,) receive the energy of each
    accepted iterate and the squared gradient norm sum_tau <w_tau, w_tau> / T computed at it
    (NaN beyond the last). work (7, T + 1, N, 3) is work space. Returns (iterations, status,
    final length, initial length).

    With `momentum`, the step direction is ``-w + beta_k m`` (Nesterov's schedule
    ``beta_k = k / (k + 3)``), ``m`` the previous accepted displacement carried to the new
    path (``-log_{phi_new}(phi_old)`` projected onto ``T C``); the momentum restarts (k = 0)
    whenever it points uphill or its step would raise the energy, and only plain gradient
    steps are halved. Accepted steps still never raise the energy.
    """
    t_steps = path.shape[0] - 1
    n = path.shape[1]
    vel = work[0]
    u = work[1]
    ut = work[2]
    cand = work[3]
    vel_c = work[4]
    spare = work[5]
    mom = work[6]
    mom[:, :, :] = 0.0
    has_mom = False
    k_mom = 0
    sq = np.empty(t_steps + 1)
    sq_c = np.empty(t_steps + 1)
    ginvs = np.empty((t_steps + 1, 3, 3))
    ginv_s = np.empty((3, 3))
    for k in range(energy_out.shape[0]):
        energy_out[k] = np.nan
        grad_out[k] = np.nan
    energy = velocities(path, wt, vel, sq)
    energy_out[0] = energy
    length0 = path_length(sq)
    eps = step
    status = STOP_MAX_ITER
    it = 0
    inv_t = 1.0 / t_steps
    while True:
        # Gram inverses of every curve on the path
        for tau in range(t_steps + 1):
            if not gram_inverse(path[tau], wi, ginvs[tau]):
                return it, STOP_PROJECTION, path_length(sq), length0
        # 1-2: the covariant integral u of the velocity, written through the velocity's
        # jumps G_tau = vel_in(tau) - vel_out(tau) (the L2 gradient of the discrete energy,
        # vel_out(tau) being vel_in(tau + 1) transported back exactly along each sample's
        # great circle): V_1 = 0, V_tau = P(V_{tau-1} - G_{tau-1}), u_tau = P(u_{tau-1}) +
        # V_tau / T. In R^n this is exactly docs/method.md's u (the part of the velocity common to
        # all tau cancels in w); on C it makes w vanish exactly where G does, so the fixed
        # point is a critical point of the discrete energy and -w stays a descent direction
        # (integrating the projected velocities themselves stalls short of it).
        for tau in range(1, t_steps):
            g = ut[tau]
            _copy2(g, vel[tau + 1])
            sphere_transport_inplace(path[tau + 1], path[tau], g)
            for i in range(n):
                g[i, 0] = vel[tau, i, 0] - g[i, 0]
                g[i, 1] = vel[tau, i, 1] - g[i, 1]
                g[i, 2] = vel[tau, i, 2] - g[i, 2]
            project_tangent_inplace(path[tau], wi, ginvs[tau], g)
        vv = spare[0]
        vv[:, :] = 0.0
        u[0, :, :] = 0.0
        for tau in range(1, t_steps + 1):
            if tau >= 2:
                for i in range(n):
                    vv[i, 0] -= ut[tau - 1, i, 0]
                    vv[i, 1] -= ut[tau - 1, i, 1]
                    vv[i, 2] -= ut[tau - 1, i, 2]
                transport_inplace(path[tau - 1], path[tau], wt, wi, ginvs[tau], vv)
            _copy2(u[tau], u[tau - 1])
            transport_inplace(path[tau - 1], path[tau], wt, wi, ginvs[tau], u[tau])
            for i in range(n):
                u[tau, i, 0] += vv[i, 0] * inv_t
                u[tau, i, 1] += vv[i, 1] * inv_t
                u[tau, i, 2] += vv[i, 2] * inv_t
        # 3: backward transport of u_T
        _copy2(ut[t_steps], u[t_steps])
        for tau in range(t_steps, 0, -1):
            _copy2(ut[tau - 1], ut[tau])
            transport_inplace(path[tau], path[tau - 1], wt, wi, ginvs[tau - 1], ut[tau - 1])
        # 4: gradient w = u - (tau / T) ut, stored in u (interior only)
        gsum = 0.0
        for tau in range(1, t_steps):
            f = tau * inv_t
            for i in range(n):
                u[tau, i, 0] -= f * ut[tau, i, 0]
                u[tau, i, 1] -= f * ut[tau, i, 1]
                u[tau, i, 2] -= f * ut[tau, i, 2]
            gsum += sqnorm(u[tau], wt)
        gsum *= inv_t
        grad_out[it] = gsum
        if gsum <= tol:
            status = STOP_GRADIENT
            break
        if it >= max_iter:
            status = STOP_MAX_ITER
            break
        # 5: step along d = -w (+ momentum), halving until the energy falls
        beta = 0.0
        if momentum and has_mom:
            dot = 0.0
            for tau in range(1, t_steps):
                for i in range(n):
                    dot -= wt[i] * (u[tau, i, 0] * mom[tau, i, 0] + u[tau, i, 1] * mom[tau, i, 1]
                                    + u[tau, i, 2] * mom[tau, i, 2])
            if dot > 0.0:
                beta = k_mom / (k_mom + 3.0)
            else:
                has_mom = False  # momentum points uphill: restart
                k_mom = 0
        accepted = False
        e_new = energy
        halvings = 0
        while True:
            d = ut  # the direction, tangent at path[tau]
            for tau in range(1, t_steps):
                for i in range(n):
                    d[tau, i, 0] = -eps * u[tau, i, 0] + beta * mom[tau, i, 0]
                    d[tau, i, 1] = -eps * u[tau, i, 1] + beta * mom[tau, i, 1]
                    d[tau, i, 2] = -eps * u[tau, i, 2] + beta * mom[tau, i, 2]
            _copy2(cand[0], path[0])
            _copy2(cand[t_steps], path[t_steps])
            ok = True
            for tau in range(1, t_steps):
                sphere_exp_into(path[tau], d[tau], 1.0, cand[tau])
                if project_curve_inplace(cand[tau], wi, ptol, piter, ginv_s, spare[0],
                                         spare[1]) < 0:
                    ok = False
                    break
            if ok:
                e_new = velocities(cand, wt, vel_c, sq_c)
                if e_new < energy:
                    accepted = True
                    break
            if beta > 0.0:  # drop the momentum first
                beta = 0.0
                has_mom = False
                k_mom = 0
                continue
            if halvings >= max_halvings:
                break
            eps *= 0.5
            halvings += 1
        if not accepted:
            status = STOP_ENERGY
            break
        if momentum:
            # the displacement, as a tangent vector at the new curves
            for tau in range(1, t_steps):
                for i in range(n):
                    x0 = cand[tau, i, 0]
                    x1 = cand[tau, i, 1]
                    x2 = cand[tau, i, 2]
                    y0 = path[tau, i, 0]
                    y1 = path[tau, i, 1]
                    y2 = path[tau, i, 2]
                    c = x0 * y0 + x1 * y1 + x2 * y2
                    d0 = y0 - c * x0
                    d1 = y1 - c * x1
                    d2 = y2 - c * x2
                    sn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    k = -math.atan2(sn, c) / sn if sn > 1e-300 else 0.0
                    mom[tau, i, 0] = k * d0
                    mom[tau, i, 1] = k * d1
                    mom[tau, i, 2] = k * d2
                if not gram_inverse(cand[tau], wi, ginv_s):
                    return it, STOP_PROJECTION, path_length(sq), length0
                project_tangent_inplace(cand[tau], wi, ginv_s, mom[tau])
            has_mom = True
            k_mom += 1
        for tau in range(1, t_steps):
            _copy2(path[tau], cand[tau])
        _copy3(vel, vel_c)
        _copy1(sq, sq_c)
        energy = e_new
        it += 1
        energy_out[it] = energy
    return it, status, path_length(sq), length0


@_jit
def identical(a, b):
    for i in range(a.shape[0]):
        for k in range(3):
            if a[i, k] != b[i, k]:
                return False
    return True


@_jit
def geodesic_batch(v0, v1, weights, t_steps, step, momentum, tol, max_iter, max_halvings, ptol,
                   piter, store_path, init_path, paths, lengths, energies, grads, iters, status,
                   init_lengths):
    """Straighten B curve pairs. v0, v1 (B, N, 3) on C; weights (B, N) > 0 the weights of
    each pair's metric on C (ones: the paper's). When init_path is True, paths
    (B, T + 1, N, 3) holds the starting paths; otherwise the great-circle start is built
    (into paths when store_path, into the work space otherwise)."""
    b_count = v0.shape[0]
    n = v0.shape[1]
    work = np.empty((7, t_steps + 1, n, 3))
    own = np.empty((t_steps + 1, n, 3))
    ginv = np.empty((3, 3))
    sc_u = np.empty((n, 3))
    sc_c = np.empty((n, 3))
    wi = np.empty(n)
    for b in range(b_count):
        wt = weights[b]
        for i in range(n):
            wi[i] = 1.0 / wt[i]
        if store_path or init_path:
            path = paths[b]
        else:
            path = own
        if not init_path and identical(v0[b], v1[b]):
            # d(v, v) = 0 exactly: the constant path
            for tau in range(t_steps + 1):
                _copy2(path[tau], v0[b])
            energies[b, :] = np.nan
            grads[b, :] = np.nan
            energies[b, 0] = 0.0
            grads[b, 0] = 0.0
            iters[b] = 0
            status[b] = STOP_GRADIENT
            lengths[b] = 0.0
            init_lengths[b] = 0.0
            continue
        if not init_path:
            if not great_circle_init(v0[b], v1[b], wi, path, ptol, piter, ginv, sc_u, sc_c):
                status[b] = STOP_PROJECTION
                lengths[b] = np.nan
                iters[b] = 0
                continue
        it, st, length, length0 = straighten(path, wt, wi, step, momentum, tol, max_iter,
                                             max_halvings, ptol, piter, energies[b],
                                             grads[b], work)
        iters[b] = it
        status[b] = st
        lengths[b] = length
        init_lengths[b] = length0
