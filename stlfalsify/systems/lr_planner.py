"""The rocket of ``lr-t``: its dynamics, RK4 with sensitivities, and the fuel-optimal planner.

State ``x = [x, y, theta, dx, dy, dtheta]`` (m, m, rad, m/s, m/s, rad/s), inputs the left and
right thrusts ``u1``, ``u2`` (N), model parameters ``model = [m, L2, g, I]``
(kg, m, m/s², kg m²)::

    x'' = -sin(theta) (u1 + u2) / m,  y'' = cos(theta) (u1 + u2) / m - g,
    theta'' = L2 (u2 - u1) / I

One *interval* of length ``ts`` holds the thrusts constant (ZOH) and is integrated by
``substeps`` classical RK4 steps; :func:`rk4_interval_sens` also returns the exact
derivatives of that discrete map (the RK4 stages differentiated with the analytic
Jacobians), so the linearised models below are the Jacobians of the very map they linearise.

Planner (:func:`plan`): the MathWorks example's offline multistage NMPC, ``n`` intervals,
``u_min <= u <= u_max``, ``y >= y_min`` at stages 1..n, terminal state ``x_n = x_target``,
cost ``sum(u1 + u2)`` plus ``weight / 2 |u - anchor|^2``. Solved by sequential convex
programming on the thrust sequence (single shooting, :func:`scp`): each iteration
linearises the terminal state and the heights in the thrusts and solves the QP
``min grad' d + (rho + weight)/2 |d|^2`` over the step ``d`` (the proximal term ``rho`` makes
the linear fuel cost strictly convex; the terminal equality is a pair of inequalities)
with :func:`~stlfalsify.systems.controllers.qp.solve_qp_factored`, warm-started from the
previous active set. A step is accepted when it lowers the l1 merit ``cost + mu *
violation`` (``mu`` above twice the largest QP multiplier), after which ``rho`` shrinks; a
rejected step raises ``rho``. It stops when the violation (terminal error, height deficit)
and the last step (N), accepted or rejected, are both below ``tol``: near the optimum
round-off can reject every further step, and the shrinking rejected steps then end the
search (counting only accepted steps left xpos0 = +-0.004 m at the iteration limit).

The fuel cost alone is degenerate: a vertical landing in a fixed time uses ``m g n`` in every
profile (the vertical momentum balance), so only the small tilt loss separates plans and a
pure proximal SCP crawls. :func:`plan` therefore first solves the vertical landing from
zero thrust (MATLAB's initial guess; affine in the thrusts, one step) and then the landing
from ``x0`` regularised towards it. (At zero thrust the linearised ``x`` cannot be steered,
``dx''/dtheta = -T cos(theta) = 0``, so the full problem cannot start there.)
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from stlfalsify.systems.controllers.qp import QP_OPTIMAL, solve_qp_factored

F64 = NDArray[np.float64]

N_X = 6  # state size
N_U = 2  # thrusters
_M, _L2, _G, _I = range(4)  # model vector indices

#: Status codes of :func:`plan`.
PLAN_CONVERGED = 1
PLAN_MAX_ITER = 0
PLAN_QP_FAILED = -1


@njit(cache=True)
def dynamics(x: F64, u1: float, u2: float, model: F64, out: F64) -> None:
    """Write ``dx/dt`` of the rocket at state ``x`` under thrusts ``u1``, ``u2`` into ``out``."""
    thrust = u1 + u2
    s, c = np.sin(x[2]), np.cos(x[2])
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = -s * thrust / model[_M]
    out[4] = c * thrust / model[_M] - model[_G]
    out[5] = model[_L2] * (u2 - u1) / model[_I]


@njit(cache=True)
def rk4_interval(x: F64, u1: float, u2: float, model: F64, ts: float, substeps: int) -> F64:
    """State after ``ts`` seconds of constant thrusts: ``substeps`` RK4 steps (a new array)."""
    h = ts / substeps
    y = x.copy()
    k1, k2, k3, k4 = np.empty(N_X), np.empty(N_X), np.empty(N_X), np.empty(N_X)
    tmp = np.empty(N_X)
    for _ in range(substeps):
        dynamics(y, u1, u2, model, k1)
        for i in range(N_X):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        dynamics(tmp, u1, u2, model, k2)
        for i in range(N_X):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        dynamics(tmp, u1, u2, model, k3)
        for i in range(N_X):
            tmp[i] = y[i] + h * k3[i]
        dynamics(tmp, u1, u2, model, k4)
        for i in range(N_X):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return y


@njit(cache=True)
def _stage_sens(xs, ss, u1, u2, model, kd):
    """``kd = d f(xs) / d[x0, u]`` (6, 8) given the stage state's sensitivity ``ss`` (6, 8)."""
    thrust = u1 + u2
    s, c = np.sin(xs[2]), np.cos(xs[2])
    m = model[_M]
    for j in range(N_X + N_U):
        kd[0, j] = ss[3, j]
        kd[1, j] = ss[4, j]
        kd[2, j] = ss[5, j]
        kd[3, j] = -c * thrust / m * ss[2, j]
        kd[4, j] = -s * thrust / m * ss[2, j]
        kd[5, j] = 0.0
    for j in range(N_X, N_X + N_U):
        kd[3, j] -= s / m
        kd[4, j] += c / m
    arm = model[_L2] / model[_I]
    kd[5, N_X] -= arm
    kd[5, N_X + 1] += arm


@njit(cache=True)
def rk4_interval_sens(
    x: F64, u1: float, u2: float, model: F64, ts: float, substeps: int, sens: F64
) -> F64:
    """:func:`rk4_interval`, also writing ``sens = [A | B]`` (6, 8), the exact derivatives
    of the end state with respect to the start state ``x`` and the thrusts ``(u1, u2)``."""
    h = ts / substeps
    y = x.copy()
    sens[:, :] = 0.0
    for i in range(N_X):
        sens[i, i] = 1.0
    k = np.empty((4, N_X))
    kd = np.empty((4, N_X, N_X + N_U))
    xs = np.empty(N_X)
    ss = np.empty((N_X, N_X + N_U))
    weights = (0.0, 0.5, 0.5, 1.0)
    for _ in range(substeps):
        for st in range(4):
            a = weights[st] * h
            if st == 0:
                xs[:] = y
                ss[:, :] = sens
            else:
                for i in range(N_X):
                    xs[i] = y[i] + a * k[st - 1, i]
                    for j in range(N_X + N_U):
                        ss[i, j] = sens[i, j] + a * kd[st - 1, i, j]
            dynamics(xs, u1, u2, model, k[st])
            _stage_sens(xs, ss, u1, u2, model, kd[st])
        for i in range(N_X):
            y[i] += h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
            for j in range(N_X + N_U):
                sens[i, j] += h / 6.0 * (kd[0, i, j] + 2.0 * kd[1, i, j] + 2.0 * kd[2, i, j])
                sens[i, j] += h / 6.0 * kd[3, i, j]
    return y


@njit(cache=True)
def rollout_sens(x0: F64, u: F64, model: F64, ts: float, substeps: int) -> tuple[F64, F64]:
    """States ``(n + 1, 6)`` from ``x0`` under thrusts ``u`` ``(n, 2)``, and the condensed
    sensitivities ``g`` ``(n + 1, 6, 2 n)``: ``g[k] = d x_k / d u`` (``u`` flattened row-wise)."""
    n = u.shape[0]
    xs = np.empty((n + 1, N_X))
    g = np.zeros((n + 1, N_X, N_U * n))
    sens = np.empty((N_X, N_X + N_U))
    xs[0] = x0
    for k in range(n):
        xs[k + 1] = rk4_interval_sens(xs[k], u[k, 0], u[k, 1], model, ts, substeps, sens)
        for i in range(N_X):
            for c in range(N_U * k):
                s = 0.0
                for r in range(N_X):
                    s += sens[i, r] * g[k, r, c]
                g[k + 1, i, c] = s
            g[k + 1, i, N_U * k] = sens[i, N_X]
            g[k + 1, i, N_U * k + 1] = sens[i, N_X + 1]
    return xs, g


@njit(cache=True)
def rollout(x0: F64, u: F64, model: F64, ts: float, substeps: int) -> F64:
    """States ``(n + 1, 6)`` from ``x0`` under the thrusts ``u`` ``(n, 2)``."""
    n = u.shape[0]
    xs = np.empty((n + 1, N_X))
    xs[0] = x0
    for k in range(n):
        xs[k + 1] = rk4_interval(xs[k], u[k, 0], u[k, 1], model, ts, substeps)
    return xs


@njit(cache=True)
def _violation(xs, x_target, y_min):
    """``sum |x_n - x_target| + sum max(0, y_min - y_k)`` over stages 1..n."""
    n = xs.shape[0] - 1
    v = 0.0
    for i in range(N_X):
        v += abs(xs[n, i] - x_target[i])
    for k in range(1, n + 1):
        v += max(0.0, y_min - xs[k, 1])
    return v


@njit(cache=True)
def _cost(u, anchor, weight):
    """``sum(u) + weight / 2 |u - anchor|^2``."""
    s = 0.0
    for k in range(u.shape[0]):
        for j in range(N_U):
            s += u[k, j] + 0.5 * weight * (u[k, j] - anchor[k, j]) ** 2
    return s


@njit(cache=True)
def scp(x0, u, anchor, weight, ts, model, bounds, x_target, substeps, max_iter, tol):
    """SCP iterations of :func:`plan` from the thrusts ``u`` ``(n, 2)``, on the cost
    ``sum(u) + weight / 2 |u - anchor|^2``."""
    u_min, u_max, y_min = bounds[0], bounds[1], bounds[2]
    n = u.shape[0]
    nz = N_U * n
    n_rows = (n - 1) + 2 * N_X
    a = np.empty((n_rows, nz))
    b = np.empty(n_rows)
    lb, ub = np.empty(nz), np.empty(nz)
    f = np.empty(nz)
    j0 = np.zeros((nz, nz))
    active = np.zeros(nz + 1, np.int64)
    rho, rho_min, rho_max = 1.0, 1e-4, 1e8
    mu = 10.0
    xs, g = rollout_sens(x0, u, model, ts, substeps)
    fuel = _cost(u, anchor, weight)
    viol = _violation(xs, x_target, y_min)
    step = np.inf
    for it in range(max_iter):
        if viol < tol and step < tol:
            return xs, u, PLAN_CONVERGED, it
        for k in range(1, n):  # -g_y d <= y_k - y_min
            for c in range(nz):
                a[k - 1, c] = -g[k, 1, c]
            b[k - 1] = xs[k, 1] - y_min
        for i in range(N_X):  # g_n d = x_target - x_n, as two inequalities
            r = n - 1 + 2 * i
            for c in range(nz):
                a[r, c] = g[n, i, c]
                a[r + 1, c] = -g[n, i, c]
            b[r] = x_target[i] - xs[n, i]
            b[r + 1] = -b[r]
        for k in range(n):
            for j in range(N_U):
                lb[N_U * k + j] = u_min - u[k, j]
                ub[N_U * k + j] = u_max - u[k, j]
                f[N_U * k + j] = 1.0 + weight * (u[k, j] - anchor[k, j])
        for i in range(nz):
            j0[i, i] = 1.0 / np.sqrt(rho + weight)
        d, lam, status, _ = solve_qp_factored(j0, f, lb, ub, a, b, active, 50 * nz)
        if status != QP_OPTIMAL:
            return xs, u, PLAN_QP_FAILED, it
        mu = max(mu, 2.0 * lam[2 * nz :].max())
        u_new = u + d.reshape((n, N_U))
        for k in range(n):
            for j in range(N_U):
                u_new[k, j] = min(max(u_new[k, j], u_min), u_max)
        xs_new = rollout(x0, u_new, model, ts, substeps)
        fuel_new = _cost(u_new, anchor, weight)
        viol_new = _violation(xs_new, x_target, y_min)
        if fuel_new + mu * viol_new <= fuel + mu * viol + 1e-12 * (1.0 + fuel):
            step = np.abs(d).max()
            u, fuel, viol = u_new, fuel_new, viol_new
            xs, g = rollout_sens(x0, u, model, ts, substeps)
            rho = max(rho / 3.0, rho_min)
        else:  # rejected: a smaller trust region; the QP's step measures what is left to gain
            step = np.abs(d).max()
            rho = min(rho * 10.0, rho_max)
    if viol < tol and step < tol:
        return xs, u, PLAN_CONVERGED, max_iter
    return xs, u, PLAN_MAX_ITER, max_iter


@njit(cache=True)
def plan(
    x0: F64,
    n: int,
    ts: float,
    model: F64,
    bounds: F64,
    x_target: F64,
    weight: float,
    substeps: int,
    max_iter: int,
    tol: float,
) -> tuple[F64, F64, int, int]:
    """Fuel-optimal landing from ``x0`` over ``n`` intervals of ``ts`` s (module docstring),
    ``bounds = [u_min, u_max, y_min]`` (N, N, m).

    Two SCP phases: the vertical landing from ``[x_target[0], y0, 0, 0, dy0, 0]`` starting
    at zero thrust (the toolbox's ``u0 = [0; 0]``; its dynamics are affine in the thrusts, so
    the first step solves it), then the full landing from ``x0``, starting at and
    regularised towards that vertical plan with ``weight`` (1/N; 0: the pure fuel cost).

    Returns ``(xs (n + 1, 6), u (n, 2), status, iterations)``; ``status`` is
    :data:`PLAN_CONVERGED`, :data:`PLAN_MAX_ITER` (``max_iter`` SCP iterations in a phase
    without convergence) or :data:`PLAN_QP_FAILED` (a linearised QP infeasible); the last
    accepted iterate is returned in every case.
    """
    vertical = x0.copy()
    vertical[0], vertical[2], vertical[3], vertical[5] = x_target[0], 0.0, 0.0, 0.0
    zero = np.zeros((n, N_U))
    _, u_v, status, it1 = scp(
        vertical, zero, zero, 0.0, ts, model, bounds, x_target, substeps, max_iter, tol
    )
    if status != PLAN_CONVERGED:
        return rollout(x0, u_v, model, ts, substeps), u_v, status, it1
    xs, u, status, it2 = scp(
        x0, u_v.copy(), u_v, weight, ts, model, bounds, x_target, substeps, max_iter, tol
    )
    return xs, u, status, it1 + it2
