"""The offline planner of ``apv-t``: the card's 100-step parking NLMPC, solved by sequential
convex programming (SCP) with the repo's dense QP solver, compiled with numba.

Problem (card §5.1; SI units: m, s, rad). Kinematic bicycle of the rear-axle pose
``X = [x, y, theta]`` with inputs ``U = [v, delta]`` held over ``h = 0.1`` s
(:func:`arc_step`, the exact solution for held inputs), ``N = 100`` steps::

    min_U  sum_{i=1}^{N} (X_i - s)' Q_p (X_i - s) + U_{i-1}' R_p U_{i-1}
           + (X_N - s)' Q_t (X_N - s) + U_{N-1}' R_t U_{N-1}
    s.t.   |v| <= 6.5, |delta| <= pi/4,
           dist(ego box at X_i, obstacle j) >= 0.1   for i = 1..N and every obstacle j,

``s`` the target pose. Single shooting: the 200 inputs are the variables, the states the
roll-out from the start pose. The ego box (length x width, centre ``centre_offset`` ahead of
the rear axle) is covered by ``n`` discs along its axis; a disc of radius ``r`` at ``p`` is
clear of an axis-aligned obstacle box when ``sdf_box(p) - r >= margin``, which implies the
box-to-box condition (conservative by at most ``r - width/2``).

SCP iteration (:func:`scp`). Around the current inputs ``U``: roll out the states and the
step Jacobians ``A_i, B_i``, Gauss-Newton model of the cost with a Levenberg-Marquardt
term, collision constraints linearised in the state (those within :data:`BAND` of the
margin, re-screened every iteration), each with its own elastic variable ``e >= 0``
(``g + G dX_i + e >= 0``, cost ``penalty e``: an l1 exact penalty, so the QP is always
feasible and an infeasible start is driven to feasibility), input bounds and a box trust
region on ``dU``. The QP keeps the stage structure (states and inputs, the linearised
dynamics as equalities) and is solved by :func:`ocp_qp`, a primal-dual interior-point
method whose Newton systems are Riccati recursions (O(N) per iteration). The step is
accepted when the merit ``J + penalty * total violation`` decreases by at least 10 % of the
model's prediction; the trust region grows on good steps and shrinks on rejected ones.
Stop when the predicted decrease is below ``tol`` (relative) with no violation, or after
``max_iter``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# -- kinematics -----------------------------------------------------------------------------

_SERIES = 1e-4  # |a| below which the arc functions use their Taylor series
BAND = 0.5  # m, collision rows within this of violation enter the SCP subproblem


@njit(cache=True)
def _arc_functions(a):
    """``(sin a / a, (1 - cos a) / a)`` and their derivatives in ``a``."""
    if abs(a) < _SERIES:
        a2 = a * a
        return 1.0 - a2 / 6.0, a / 2.0 - a * a2 / 24.0, -a / 3.0, 0.5 - a2 / 8.0
    s, c = np.sin(a), np.cos(a)
    return s / a, (1.0 - c) / a, (a * c - s) / (a * a), (a * s - 1.0 + c) / (a * a)


@njit(cache=True)
def arc_step(x, y, th, v, delta, h, wheelbase):
    """Pose after ``h`` s of the kinematic bicycle at constant speed ``v`` (m/s) and steering
    ``delta`` (rad): a circular arc of heading change ``a = v h tan(delta) / L``."""
    a = v * h * np.tan(delta) / wheelbase
    sx, sy, _, _ = _arc_functions(a)
    c, s = np.cos(th), np.sin(th)
    return x + v * h * (c * sx - s * sy), y + v * h * (s * sx + c * sy), th + a


@njit(cache=True)
def arc_step_jacobian(x, y, th, v, delta, h, wheelbase, jac_x, jac_u):
    """:func:`arc_step`, writing ``d(next)/dX`` into ``jac_x`` (3, 3) and ``d(next)/dU`` into
    ``jac_u`` (3, 2)."""
    tan_d = np.tan(delta)
    a = v * h * tan_d / wheelbase
    da_dv, da_dd = h * tan_d / wheelbase, v * h / (wheelbase * np.cos(delta) ** 2)
    sx, sy, dsx, dsy = _arc_functions(a)
    c, s = np.cos(th), np.sin(th)
    px, py = c * sx - s * sy, s * sx + c * sy  # displacement per (v h)
    dpx, dpy = c * dsx - s * dsy, s * dsx + c * dsy  # its derivative in a
    vh = v * h
    jac_x[:, :] = 0.0
    jac_x[0, 0] = jac_x[1, 1] = jac_x[2, 2] = 1.0
    jac_x[0, 2], jac_x[1, 2] = -vh * py, vh * px
    jac_u[0, 0] = h * px + vh * dpx * da_dv
    jac_u[1, 0] = h * py + vh * dpy * da_dv
    jac_u[0, 1], jac_u[1, 1] = vh * dpx * da_dd, vh * dpy * da_dd
    jac_u[2, 0], jac_u[2, 1] = da_dv, da_dd
    return x + vh * px, y + vh * py, th + a


@njit(cache=True)
def rollout(x0, u, h, wheelbase):
    """States ``(N + 1, 3)`` from the pose ``x0`` (3,) under the inputs ``u`` (N, 2)."""
    n = u.shape[0]
    xs = np.empty((n + 1, 3))
    xs[0] = x0
    for i in range(n):
        xs[i + 1, 0], xs[i + 1, 1], xs[i + 1, 2] = arc_step(
            xs[i, 0], xs[i, 1], xs[i, 2], u[i, 0], u[i, 1], h, wheelbase
        )
    return xs


@njit(cache=True)
def rollout_sensitivities(x0, u, h, wheelbase):
    """States ``(N + 1, 3)`` and ``S`` ``(N + 1, 3, 2 N)``: ``S[i] = dX_i / d(u.ravel())``."""
    n = u.shape[0]
    xs = np.empty((n + 1, 3))
    sens = np.zeros((n + 1, 3, 2 * n))
    jx, ju = np.empty((3, 3)), np.empty((3, 2))
    xs[0] = x0
    for i in range(n):
        xs[i + 1, 0], xs[i + 1, 1], xs[i + 1, 2] = arc_step_jacobian(
            xs[i, 0], xs[i, 1], xs[i, 2], u[i, 0], u[i, 1], h, wheelbase, jx, ju
        )
        for col in range(2 * i):  # jx = I + [0 0 a; 0 0 b; 0 0 0]: theta feeds x and y
            sens[i + 1, 0, col] = sens[i, 0, col] + jx[0, 2] * sens[i, 2, col]
            sens[i + 1, 1, col] = sens[i, 1, col] + jx[1, 2] * sens[i, 2, col]
            sens[i + 1, 2, col] = sens[i, 2, col]
        for r in range(3):
            sens[i + 1, r, 2 * i], sens[i + 1, r, 2 * i + 1] = ju[r, 0], ju[r, 1]
    return xs, sens


# -- collision geometry ---------------------------------------------------------------------


@njit(cache=True)
def box_sdf(px, py, box):
    """Signed distance (m) from ``(px, py)`` to the axis-aligned ``box = [cx, cy, hx, hy]``
    (centre, half sizes; negative inside) and its gradient ``(gx, gy)``."""
    dx, dy = px - box[0], py - box[1]
    qx, qy = abs(dx) - box[2], abs(dy) - box[3]
    sgx, sgy = 1.0 if dx >= 0.0 else -1.0, 1.0 if dy >= 0.0 else -1.0
    if qx > 0.0 or qy > 0.0:
        ox, oy = max(qx, 0.0), max(qy, 0.0)
        d = np.hypot(ox, oy)
        return d, sgx * ox / d, sgy * oy / d
    if qx > qy:
        return qx, sgx, 0.0
    return qy, 0.0, sgy


@njit(cache=True)
def disc_layout(length, width, centre_offset, n_discs):
    """Offsets (m, ahead of the rear axle) ``(n,)`` and radius of ``n`` discs covering the ego
    box: equal slices of the length, each disc the slice's circumscribed circle."""
    piece = length / n_discs
    offsets = np.empty(n_discs)
    for k in range(n_discs):
        offsets[k] = centre_offset - 0.5 * length + (k + 0.5) * piece
    return offsets, np.hypot(0.5 * piece, 0.5 * width)


@njit(cache=True)
def clearance(xs, offsets, radius, obstacles):
    """Smallest disc clearance ``sdf - radius`` (m) over the states ``xs[1:]``, the discs and
    the obstacles (the planner requires it to be >= margin)."""
    worst = np.inf
    for i in range(1, xs.shape[0]):
        c, s = np.cos(xs[i, 2]), np.sin(xs[i, 2])
        for off in offsets:
            px, py = xs[i, 0] + off * c, xs[i, 1] + off * s
            for j in range(obstacles.shape[0]):
                worst = min(worst, box_sdf(px, py, obstacles[j])[0] - radius)
    return worst


# -- SCP ------------------------------------------------------------------------------------


@njit(cache=True)
def plan_cost(xs, u, ref, q, r):
    """``sum_i (X_i - ref_i)' diag(q_i) (X_i - ref_i) + sum_i U_i' diag(r_i) U_i`` of the
    states ``xs`` (N + 1, 3) and inputs ``u`` (N, 2); ``ref``, ``q`` (N + 1, 3), ``r`` (N, 2)."""
    j = 0.0
    for i in range(xs.shape[0]):
        for k in range(3):
            j += q[i, k] * (xs[i, k] - ref[i, k]) ** 2
    for i in range(u.shape[0]):
        for k in range(2):
            j += r[i, k] * u[i, k] ** 2
    return j


@njit(cache=True)
def violation(xs, offsets, radius, obstacles, margin):
    """Total collision violation ``sum max(0, margin - (sdf - radius))`` (m) over the states
    ``xs[1:]``, the discs and the obstacles (the l1 penalty of the SCP merit)."""
    total = 0.0
    for i in range(1, xs.shape[0]):
        c, s = np.cos(xs[i, 2]), np.sin(xs[i, 2])
        for off in offsets:
            px, py = xs[i, 0] + off * c, xs[i, 1] + off * s
            for j in range(obstacles.shape[0]):
                total += max(0.0, margin + radius - box_sdf(px, py, obstacles[j])[0])
    return total


@njit(cache=True)
def _linearise(x0, u, h, wheelbase, xs, a_mat, b_mat):
    """Roll-out ``xs`` (N + 1, 3) and the step Jacobians ``a_mat`` (N, 3, 3), ``b_mat``
    (N, 3, 2) along it."""
    xs[0] = x0
    for i in range(u.shape[0]):
        xs[i + 1, 0], xs[i + 1, 1], xs[i + 1, 2] = arc_step_jacobian(
            xs[i, 0], xs[i, 1], xs[i, 2], u[i, 0], u[i, 1], h, wheelbase, a_mat[i], b_mat[i]
        )


@njit(cache=True)
def _collision_rows(xs, offsets, radius, obstacles, margin, band, g, gmat, count):
    """Per state ``i >= 1`` the linearised collision rows ``g + G dX_i >= 0`` (``g = sdf -
    radius - margin``, ``G = dg/dX``) with ``g <= band`` into ``g`` (N + 1, M), ``gmat``
    (N + 1, M, 3) and their number into ``count`` (N + 1)."""
    count[0] = 0
    for i in range(1, xs.shape[0]):
        c, s = np.cos(xs[i, 2]), np.sin(xs[i, 2])
        m = 0
        for off in offsets:
            px, py = xs[i, 0] + off * c, xs[i, 1] + off * s
            for j in range(obstacles.shape[0]):
                d, gx, gy = box_sdf(px, py, obstacles[j])
                value = d - radius - margin
                if value > band:
                    continue
                g[i, m] = value
                gmat[i, m, 0], gmat[i, m, 1] = gx, gy
                gmat[i, m, 2] = gx * (-off * s) + gy * (off * c)  # d sdf / d theta
                m += 1
        count[i] = m


@njit(cache=True)
def _riccati_factor(a_mat, b_mat, qq, rr, kk, quu_inv, qux):
    """Backward Riccati recursion of the LQ problem ``min sum_i 1/2 dX_i' qq_i dX_i + 1/2
    dU_i' diag(rr_i) dU_i + (linear)`` s.t. ``dX_{i+1} = A_i dX_i + B_i dU_i``: the gains
    ``kk`` (N, 2, 3), ``quu_inv`` (N, 2, 2), ``qux`` (N, 2, 3). Returns False when a 2 x 2
    block is not positive definite."""
    n = a_mat.shape[0]
    v = qq[n].copy()
    va, vb = np.empty((3, 3)), np.empty((3, 2))
    for i in range(n - 1, -1, -1):
        a, b = a_mat[i], b_mat[i]
        for r in range(3):
            for c in range(3):
                va[r, c] = v[r, 0] * a[0, c] + v[r, 1] * a[1, c] + v[r, 2] * a[2, c]
            for c in range(2):
                vb[r, c] = v[r, 0] * b[0, c] + v[r, 1] * b[1, c] + v[r, 2] * b[2, c]
        q00 = rr[i, 0] + b[0, 0] * vb[0, 0] + b[1, 0] * vb[1, 0] + b[2, 0] * vb[2, 0]
        q01 = b[0, 0] * vb[0, 1] + b[1, 0] * vb[1, 1] + b[2, 0] * vb[2, 1]
        q11 = rr[i, 1] + b[0, 1] * vb[0, 1] + b[1, 1] * vb[1, 1] + b[2, 1] * vb[2, 1]
        det = q00 * q11 - q01 * q01
        if not (q00 > 0.0 and det > 0.0):
            return False
        inv = quu_inv[i]
        inv[0, 0], inv[0, 1], inv[1, 0], inv[1, 1] = q11 / det, -q01 / det, -q01 / det, q00 / det
        for r in range(2):
            for c in range(3):
                qux[i, r, c] = b[0, r] * va[0, c] + b[1, r] * va[1, c] + b[2, r] * va[2, c]
        for r in range(2):
            for c in range(3):
                kk[i, r, c] = -(inv[r, 0] * qux[i, 0, c] + inv[r, 1] * qux[i, 1, c])
        for r in range(3):
            for c in range(r, 3):
                s = qq[i, r, c] + a[0, r] * va[0, c] + a[1, r] * va[1, c] + a[2, r] * va[2, c]
                s += qux[i, 0, r] * kk[i, 0, c] + qux[i, 1, r] * kk[i, 1, c]
                v[r, c] = v[c, r] = s
    return True


@njit(cache=True)
def _riccati_solve(a_mat, b_mat, kk, quu_inv, qux, gx, gu, dx, du):
    """The LQ minimiser ``dx`` (N + 1, 3) (``dx_0 = 0``), ``du`` (N, 2) for the linear terms
    ``gx`` (N + 1, 3), ``gu`` (N, 2), with the factorisation of :func:`_riccati_factor`."""
    n = a_mat.shape[0]
    v = gx[n].copy()
    kff = np.empty((n, 2))
    for i in range(n - 1, -1, -1):
        a, b = a_mat[i], b_mat[i]
        qu0 = gu[i, 0] + b[0, 0] * v[0] + b[1, 0] * v[1] + b[2, 0] * v[2]
        qu1 = gu[i, 1] + b[0, 1] * v[0] + b[1, 1] * v[1] + b[2, 1] * v[2]
        k0 = -(quu_inv[i, 0, 0] * qu0 + quu_inv[i, 0, 1] * qu1)
        k1 = -(quu_inv[i, 1, 0] * qu0 + quu_inv[i, 1, 1] * qu1)
        kff[i, 0], kff[i, 1] = k0, k1
        v0 = gx[i, 0] + a[0, 0] * v[0] + a[1, 0] * v[1] + a[2, 0] * v[2]
        v1 = gx[i, 1] + a[0, 1] * v[0] + a[1, 1] * v[1] + a[2, 1] * v[2]
        v2 = gx[i, 2] + a[0, 2] * v[0] + a[1, 2] * v[1] + a[2, 2] * v[2]
        v[0] = v0 + qux[i, 0, 0] * k0 + qux[i, 1, 0] * k1
        v[1] = v1 + qux[i, 0, 1] * k0 + qux[i, 1, 1] * k1
        v[2] = v2 + qux[i, 0, 2] * k0 + qux[i, 1, 2] * k1
    dx[0] = 0.0
    for i in range(n):
        a, b, k = a_mat[i], b_mat[i], kk[i]
        for r in range(2):
            du[i, r] = kff[i, r] + k[r, 0] * dx[i, 0] + k[r, 1] * dx[i, 1] + k[r, 2] * dx[i, 2]
        for r in range(3):
            s = a[r, 0] * dx[i, 0] + a[r, 1] * dx[i, 1] + a[r, 2] * dx[i, 2]
            dx[i + 1, r] = s + b[r, 0] * du[i, 0] + b[r, 1] * du[i, 1]


@njit(cache=True)
def _max_step(x, dx, alpha):
    """Largest ``t <= alpha`` with ``x + t dx >= 0`` (``x > 0``)."""
    if dx < 0.0:
        return min(alpha, -x / dx)
    return alpha


@njit(cache=True)
def ocp_qp(a_mat, b_mat, qd, qg, rd, rg, lo, hi, g, gmat, count, rho, max_iter, tol, dx, du):
    """Solve the SCP subproblem, a convex QP with the stage structure of an optimal control
    problem, by a primal-dual interior-point method (Mehrotra predictor-corrector) whose
    Newton systems are solved by a Riccati recursion (O(N) per iteration)::

        min  sum_{i=1}^{N} 1/2 dX_i' diag(qd_i) dX_i + qg_i' dX_i
           + sum_{i=0}^{N-1} 1/2 dU_i' diag(rd_i) dU_i + rg_i' dU_i + rho sum_rows e
        s.t. dX_0 = 0, dX_{i+1} = A_i dX_i + B_i dU_i, lo_i <= dU_i <= hi_i,
             g_ir + G_ir' dX_i + e_ir >= 0, e_ir >= 0   (the rows of :func:`_collision_rows`),

    ``e`` the elastic variables (an l1 exact penalty: the QP is always feasible). Writes the
    solution into ``dx`` (N + 1, 3), ``du`` (N, 2); returns True on convergence (complementarity
    and the residuals of the linear KKT equations below ``tol`` relative)."""
    n = a_mat.shape[0]
    mr = g.shape[1]
    # iterates: bound slacks / multipliers, elastic e, row slack s1, multipliers l1 (row), l2 (e)
    sl, sh, ll, lh = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    e, s1, l1, l2 = (
        np.empty((n + 1, mr)),
        np.empty((n + 1, mr)),
        np.empty((n + 1, mr)),
        np.empty((n + 1, mr)),
    )
    dx[:] = 0.0
    du[:] = 0.0
    n_comp = 0
    for i in range(n):
        for k in range(2):
            sl[i, k], sh[i, k] = max(-lo[i, k], 1.0), max(hi[i, k], 1.0)
            ll[i, k] = lh[i, k] = 1.0
            n_comp += 2
    for i in range(1, n + 1):
        for m in range(count[i]):
            e[i, m] = 1.0 + max(0.0, -g[i, m])
            s1[i, m] = g[i, m] + e[i, m]
            l1[i, m] = l2[i, m] = 0.5 * rho  # so that rho - l1 - l2 = 0
            n_comp += 2
    # residuals and steps
    rdx, rdu = np.zeros((n + 1, 3)), np.zeros((n, 2))
    re, rp1 = np.zeros((n + 1, mr)), np.zeros((n + 1, mr))
    rpl, rph = np.zeros((n, 2)), np.zeros((n, 2))
    rcl, rch = np.zeros((n, 2)), np.zeros((n, 2))
    rc1, rc2 = np.zeros((n + 1, mr)), np.zeros((n + 1, mr))
    qq, rr = np.zeros((n + 1, 3, 3)), np.zeros((n, 2))
    gx, gu = np.zeros((n + 1, 3)), np.zeros((n, 2))
    kk, quu_inv, qux = np.empty((n, 2, 3)), np.empty((n, 2, 2)), np.empty((n, 2, 3))
    ddx, ddu = np.zeros((n + 1, 3)), np.zeros((n, 2))
    dsl, dsh, dll, dlh = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    de, ds1 = np.zeros((n + 1, mr)), np.zeros((n + 1, mr))
    dl1, dl2 = np.zeros((n + 1, mr)), np.zeros((n + 1, mr))
    w1d, rho_e = np.zeros((n + 1, mr)), np.zeros((n + 1, mr))
    rfac = 1.0  # the KKT equations are linear: their residuals shrink by (1 - step)
    for it in range(max_iter):
        # residuals of the KKT conditions
        mu = 0.0
        for i in range(n):
            for k in range(2):
                rdu[i, k] = rd[i, k] * du[i, k] + rg[i, k] - ll[i, k] + lh[i, k]
                rpl[i, k] = du[i, k] - lo[i, k] - sl[i, k]
                rph[i, k] = hi[i, k] - du[i, k] - sh[i, k]
                mu += sl[i, k] * ll[i, k] + sh[i, k] * lh[i, k]
        rdx[0] = 0.0
        for i in range(1, n + 1):
            for k in range(3):
                rdx[i, k] = qd[i, k] * dx[i, k] + qg[i, k]
            for m in range(count[i]):
                gm = gmat[i, m]
                for k in range(3):
                    rdx[i, k] -= l1[i, m] * gm[k]
                re[i, m] = rho - l1[i, m] - l2[i, m]
                rp1[i, m] = g[i, m] + gm[0] * dx[i, 0] + gm[1] * dx[i, 1] + gm[2] * dx[i, 2]
                rp1[i, m] += e[i, m] - s1[i, m]
                mu += s1[i, m] * l1[i, m] + e[i, m] * l2[i, m]
        mu /= max(n_comp, 1)
        if mu <= tol and rfac <= tol:
            return True, it
        # the condensed Newton matrix (depends on the weights W = multiplier / slack)
        for i in range(n):
            for k in range(2):
                rr[i, k] = rd[i, k] + ll[i, k] / sl[i, k] + lh[i, k] / sh[i, k]
        for i in range(1, n + 1):
            qq[i] = 0.0
            for k in range(3):
                qq[i, k, k] = qd[i, k]
            for m in range(count[i]):
                w1 = l1[i, m] / s1[i, m]
                d = w1 + l2[i, m] / e[i, m]
                w1d[i, m] = w1 / d
                w = w1 * (1.0 - w1d[i, m])
                gm = gmat[i, m]
                for r in range(3):
                    for c in range(3):
                        qq[i, r, c] += w * gm[r] * gm[c]
        if not _riccati_factor(a_mat, b_mat, qq, rr, kk, quu_inv, qux):
            return False, it
        sigma_mu = 0.0
        for corrector in range(2):
            for i in range(n):
                for k in range(2):
                    rcl[i, k] = sl[i, k] * ll[i, k] - sigma_mu
                    rch[i, k] = sh[i, k] * lh[i, k] - sigma_mu
                    if corrector:
                        rcl[i, k] += dsl[i, k] * dll[i, k]
                        rch[i, k] += dsh[i, k] * dlh[i, k]
                    gu[i, k] = rdu[i, k] + (rcl[i, k] + ll[i, k] * rpl[i, k]) / sl[i, k]
                    gu[i, k] -= (rch[i, k] + lh[i, k] * rph[i, k]) / sh[i, k]
            for i in range(1, n + 1):
                for k in range(3):
                    gx[i, k] = rdx[i, k]
                for m in range(count[i]):
                    rc1[i, m] = s1[i, m] * l1[i, m] - sigma_mu
                    rc2[i, m] = e[i, m] * l2[i, m] - sigma_mu
                    if corrector:
                        rc1[i, m] += ds1[i, m] * dl1[i, m]
                        rc2[i, m] += de[i, m] * dl2[i, m]
                    w1 = l1[i, m] / s1[i, m]
                    d = w1 + l2[i, m] / e[i, m]
                    rho_e[i, m] = -re[i, m] - w1 * rp1[i, m] - rc1[i, m] / s1[i, m]
                    rho_e[i, m] -= rc2[i, m] / e[i, m]
                    coef = w1 * rho_e[i, m] / d + w1 * rp1[i, m] + rc1[i, m] / s1[i, m]
                    gm = gmat[i, m]
                    for k in range(3):
                        gx[i, k] += coef * gm[k]
            gx[0] = 0.0
            _riccati_solve(a_mat, b_mat, kk, quu_inv, qux, gx, gu, ddx, ddu)
            alpha = 2.0
            for i in range(n):
                for k in range(2):
                    dsl[i, k] = ddu[i, k] + rpl[i, k]
                    dll[i, k] = (-rcl[i, k] - ll[i, k] * dsl[i, k]) / sl[i, k]
                    dsh[i, k] = -ddu[i, k] + rph[i, k]
                    dlh[i, k] = (-rch[i, k] - lh[i, k] * dsh[i, k]) / sh[i, k]
                    alpha = _max_step(sl[i, k], dsl[i, k], alpha)
                    alpha = _max_step(ll[i, k], dll[i, k], alpha)
                    alpha = _max_step(sh[i, k], dsh[i, k], alpha)
                    alpha = _max_step(lh[i, k], dlh[i, k], alpha)
            for i in range(1, n + 1):
                for m in range(count[i]):
                    gm = gmat[i, m]
                    gd = gm[0] * ddx[i, 0] + gm[1] * ddx[i, 1] + gm[2] * ddx[i, 2]
                    w1 = l1[i, m] / s1[i, m]
                    d = w1 + l2[i, m] / e[i, m]
                    de[i, m] = (rho_e[i, m] - w1 * gd) / d
                    ds1[i, m] = gd + de[i, m] + rp1[i, m]
                    dl1[i, m] = (-rc1[i, m] - l1[i, m] * ds1[i, m]) / s1[i, m]
                    dl2[i, m] = (-rc2[i, m] - l2[i, m] * de[i, m]) / e[i, m]
                    alpha = _max_step(e[i, m], de[i, m], alpha)
                    alpha = _max_step(s1[i, m], ds1[i, m], alpha)
                    alpha = _max_step(l1[i, m], dl1[i, m], alpha)
                    alpha = _max_step(l2[i, m], dl2[i, m], alpha)
            if corrector == 0:  # Mehrotra's centring from the affine step
                alpha = min(alpha, 1.0)
                mu_aff = 0.0
                for i in range(n):
                    for k in range(2):
                        mu_aff += (sl[i, k] + alpha * dsl[i, k]) * (ll[i, k] + alpha * dll[i, k])
                        mu_aff += (sh[i, k] + alpha * dsh[i, k]) * (lh[i, k] + alpha * dlh[i, k])
                for i in range(1, n + 1):
                    for m in range(count[i]):
                        mu_aff += (s1[i, m] + alpha * ds1[i, m]) * (l1[i, m] + alpha * dl1[i, m])
                        mu_aff += (e[i, m] + alpha * de[i, m]) * (l2[i, m] + alpha * dl2[i, m])
                mu_aff /= max(n_comp, 1)
                sigma_mu = min(1.0, (mu_aff / mu) ** 3) * mu
        alpha = min(1.0, 0.995 * alpha)
        rfac *= 1.0 - alpha
        for i in range(n + 1):
            for k in range(3):
                dx[i, k] += alpha * ddx[i, k]
        for i in range(n):
            for k in range(2):
                du[i, k] += alpha * ddu[i, k]
                sl[i, k] += alpha * dsl[i, k]
                ll[i, k] += alpha * dll[i, k]
                sh[i, k] += alpha * dsh[i, k]
                lh[i, k] += alpha * dlh[i, k]
        for i in range(1, n + 1):
            for m in range(count[i]):
                e[i, m] += alpha * de[i, m]
                s1[i, m] += alpha * ds1[i, m]
                l1[i, m] += alpha * dl1[i, m]
                l2[i, m] += alpha * dl2[i, m]
    return False, max_iter


@njit(cache=True)
def scp(
    x0, u0, ref, q, r, h, wheelbase, u_max, offsets, radius,
    obstacles, margin, max_iter, tol,
):  # fmt: skip
    """Locally optimal inputs ``(N, 2)`` of :func:`plan_cost` (weights ``ref``, ``q``, ``r``)
    from the start pose ``x0`` (3,) and the initial inputs ``u0`` (N, 2) (module docstring);
    ``u_max = [v_max, delta_max]``, ``obstacles`` (m, 4) rows ``[cx, cy, hx, hy]``.

    Returns ``(u, iterations, worst clearance - margin)``.
    """
    penalty, band, prox = 1e3, BAND, 1e-7
    n = u0.shape[0]
    mr = offsets.size * obstacles.shape[0]
    u = u0.copy()
    for i in range(n):
        for k in range(2):
            u[i, k] = min(max(u[i, k], -u_max[k]), u_max[k])
    xs = np.empty((n + 1, 3))
    a_mat, b_mat = np.empty((n, 3, 3)), np.empty((n, 3, 2))
    g, gmat, count = np.zeros((n + 1, mr)), np.zeros((n + 1, mr, 3)), np.zeros(n + 1, np.int64)
    qd, qg = np.zeros((n + 1, 3)), np.zeros((n + 1, 3))
    rd, rg = np.zeros((n, 2)), np.zeros((n, 2))
    lo, hi = np.empty((n, 2)), np.empty((n, 2))
    dx, du = np.zeros((n + 1, 3)), np.zeros((n, 2))
    lyap, vb = np.zeros((3, 3)), np.zeros((3, 2))
    radius_tr = np.array([1.0, 0.2])  # trust region on (v, delta) moves
    xs_new = rollout(x0, u, h, wheelbase)
    viol = violation(xs_new, offsets, radius, obstacles, margin)
    merit = plan_cost(xs_new, u, ref, q, r) + penalty * viol
    it = 0
    while it < max_iter:
        it += 1
        _linearise(x0, u, h, wheelbase, xs, a_mat, b_mat)
        _collision_rows(xs, offsets, radius, obstacles, margin, band, g, gmat, count)
        # Gauss-Newton model of the cost; prox (1 + largest curvature of the condensed
        # Hessian in one input) as Levenberg-Marquardt damping. The condensed diagonal is
        # diag(2 r_i) + diag(B_i' P_{i+1} B_i), P_i = diag(2 q_i) + A_i' P_{i+1} A_i.
        for i in range(1, n + 1):
            for k in range(3):
                qd[i, k] = 2.0 * q[i, k]
                qg[i, k] = 2.0 * q[i, k] * (xs[i, k] - ref[i, k])
        lyap[:, :] = 0.0
        scale = 0.0
        for i in range(n - 1, -1, -1):
            for k in range(3):
                lyap[k, k] += qd[i + 1, k]
            a, b = a_mat[i], b_mat[i]
            for rr in range(3):
                for c in range(2):
                    vb[rr, c] = (
                        lyap[rr, 0] * b[0, c] + lyap[rr, 1] * b[1, c] + lyap[rr, 2] * b[2, c]
                    )
            for c in range(2):
                scale = max(scale, b[0, c] * vb[0, c] + b[1, c] * vb[1, c] + b[2, c] * vb[2, c])
            # P <- A' P A with A = I + (column 2 = [a02, a12, 0])
            p02 = lyap[0, 2] + lyap[0, 0] * a[0, 2] + lyap[0, 1] * a[1, 2]
            p12 = lyap[1, 2] + lyap[1, 0] * a[0, 2] + lyap[1, 1] * a[1, 2]
            p22 = lyap[2, 2] + a[0, 2] * (lyap[0, 2] + p02) + a[1, 2] * (lyap[1, 2] + p12)
            lyap[0, 2], lyap[1, 2], lyap[2, 2] = p02, p12, p22
            lyap[2, 0], lyap[2, 1] = p02, p12
        for i in range(n):
            for k in range(2):
                rd[i, k] = 2.0 * r[i, k] + prox * (1.0 + scale)
                rg[i, k] = 2.0 * r[i, k] * u[i, k]
                lo[i, k] = max(-u_max[k] - u[i, k], -radius_tr[k])
                hi[i, k] = min(u_max[k] - u[i, k], radius_tr[k])
        ok, _ = ocp_qp(
            a_mat, b_mat, qd, qg, rd, rg, lo, hi, g, gmat, count, penalty, 60, 1e-10, dx, du
        )
        if not ok:
            radius_tr *= 0.5
            continue
        predicted = 0.0  # model decrease of the merit
        for i in range(n):
            for k in range(2):
                predicted -= du[i, k] * (rg[i, k] + 0.5 * rd[i, k] * du[i, k])
        for i in range(1, n + 1):
            for k in range(3):
                predicted -= dx[i, k] * (qg[i, k] + 0.5 * qd[i, k] * dx[i, k])
            for m in range(count[i]):
                gm = gmat[i, m]
                lin = g[i, m] + gm[0] * dx[i, 0] + gm[1] * dx[i, 1] + gm[2] * dx[i, 2]
                predicted += penalty * (max(0.0, -g[i, m]) - max(0.0, -lin))
        u_new = u.copy()
        for i in range(n):
            for k in range(2):
                u_new[i, k] = min(max(u_new[i, k] + du[i, k], -u_max[k]), u_max[k])
        xs_new = rollout(x0, u_new, h, wheelbase)
        viol_new = violation(xs_new, offsets, radius, obstacles, margin)
        merit_new = plan_cost(xs_new, u_new, ref, q, r) + penalty * viol_new
        if predicted <= tol * (1.0 + merit) and viol <= 1e-9:
            break
        gain = merit - merit_new
        if gain >= 0.1 * predicted:
            step_max = 0.0
            for i in range(n):
                for k in range(2):
                    step_max = max(step_max, abs(du[i, k]) / radius_tr[k])
            u, merit, viol = u_new, merit_new, viol_new
            if gain >= 0.75 * predicted and step_max > 0.99:
                radius_tr *= 2.0
        else:
            radius_tr *= 0.3
            if radius_tr[0] < 1e-7:
                break
    xs = rollout(x0, u, h, wheelbase)
    return u, it, clearance(xs, offsets, radius, obstacles) - margin


@njit(cache=True, parallel=True)
def scp_batch(
    starts, u0, ref, q, r, h, wheelbase, u_max, offsets, radius,
    obstacles, margin, max_iter, tol,
):  # fmt: skip
    """:func:`scp` from each start pose ``starts`` (B, 3), all from the inputs ``u0``, in
    parallel (numba threads): the inputs ``(B, N, 2)``."""
    out = np.empty((starts.shape[0], u0.shape[0], 2))
    for b in prange(starts.shape[0]):
        out[b] = scp(
            starts[b], u0, ref, q, r, h, wheelbase, u_max, offsets, radius,
            obstacles, margin, max_iter, tol,
        )[0]  # fmt: skip
    return out
