"""``lr-t``: MathWorks' "Land a Rocket Using Multistage Nonlinear MPC" under its planner and
lander (LR).

Plant. A planar rocket (a disc of mass ``m`` with two thrusters ``L2`` either side of the
centre), state ``[x, y, theta, dx, dy, dtheta]`` (m, m, rad, m/s, m/s, rad/s), inputs the
left and right thrusts ``u1``, ``u2`` (N), dynamics in :mod:`stlfalsify.systems.lr_planner`.
The initial state is ``[xpos0, 60, 0, 0, 0, 0]``; ``xpos0`` is the only test input (a
constant, Breach's parameter). The thrusts are held over each controller sample ``Ts``
(ZOH) and the plant is integrated by ``substeps`` RK4 steps per sample (``h = Ts / 4`` by
default: 2.8e-6 from ``solve_ivp``'s DOP853 at 1e-12 tolerances over 15 s of random thrusts,
fourth order; tested). There is no ground: ``y`` may fall below 10.

Planner. The fuel-optimal landing over ``planner_intervals = 50`` samples, re-solved for
every ``xpos0`` (:func:`~stlfalsify.systems.lr_planner.plan`, sequential convex programming
with :func:`~stlfalsify.systems.controllers.qp.solve_qp_factored`; plans are cached per
``xpos0``). Its prediction model is the plant's own discretisation (RK4, ``substeps``). The
fuel cost ``sum(u1 + u2)`` is degenerate: any vertical landing in a fixed time uses
``m g N`` exactly, so only the small tilt loss is optimised; the planner adds
``plan_regularisation / 2 |u - u_v|^2`` towards the minimum-norm vertical landing ``u_v``,
which makes the plan unique (a smooth thrust ramp, 0.03 % above the fuel bound at
``xpos0 = 5``). A plan that does not converge gives an all-NaN trace (``plan_ok = 0``).

Lander. The online multistage NMPC as an LTV QP, solved every sample: 10 stages of moves
``u_k .. u_k+9``, cost ``0.1 |du_1|^2 + sum_{j=2}^{10} (|x_j - p_j|^2 + 0.1 j |du_j|^2)
+ |x_11 - p_11|^2`` (``du_1 = u_1 - u_prev``), bounds ``u_min <= u <= u_max`` and
``y_j >= y_min`` at stages 2..11, with ``p_j`` the planned point ``k + j - 1`` (the last one
held). The predictions are linearised around the previous solution shifted by one sample
(the plan's thrusts at the first sample) rolled out from the measured state, with the exact
RK4 sensitivities; ``lander_iterations`` re-linearisations around the new solution follow.
The QP is warm-started from the previous active set; if it is infeasible it is re-solved
without the height rows, and if that fails too the shifted solution is applied.

Outputs on the grid ``0:Ts:T``: the state, the thrusts (held over the sample), the
reference ``plan[min(k, N)]`` (index ``floor(t/Ts) + 1`` in MATLAB) and the absolute errors;
``v = sqrt(dx^2 + dy^2)`` (m/s), the speed, for S5 (the artifact never defines it).

DRL controller (``lr-ddpg``, registered when its weights ship, :mod:`stlfalsify.systems.agents`):
the agent replaces the lander and tracks the same cached plan on the same plant
(:func:`~stlfalsify.systems.lr_planner.rk4_interval`). Every ``agent_ts`` (0.2 s, the trained
sample time; with the RQ1 script's ``Ts = 0.1`` it still acts every 0.2 s while the reference
index advances every 0.1 s, card §3) it reads the card's observation (:func:`observe`: the
planned point, the signed errors, the velocities, the previous action, the planned
velocities) and its action, the thrusts in [0, 8] N, drives the plant directly (no saturation
block). The DRL environment (:mod:`stlfalsify.rl.envs.lr`) uses the same functions. The DRL
entry has the inputs, outputs and specs of ``lr-t``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from stlfalsify.errors import InputError
from stlfalsify.signals import Constant, InputSignal, InputSpec
from stlfalsify.systems.agents import algorithm_name, load_agent, register_trained
from stlfalsify.systems.base import GridSystem
from stlfalsify.systems.controllers.mlp import mlp_act
from stlfalsify.systems.controllers.qp import QP_OPTIMAL, factor_hessian, solve_qp_factored
from stlfalsify.systems.lr_planner import (
    N_U,
    N_X,
    PLAN_CONVERGED,
    plan,
    rk4_interval,
    rk4_interval_sens,
)
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)

F64 = NDArray[np.float64]

#: Terminal state of the plan, ``[x, y, theta, dx, dy, dtheta]``.
LANDED = (0.0, 10.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LRParams:
    """Parameters of ``lr-t`` (SI units: kg, m, s, rad, N)."""

    mass: float = 1.0  # kg, m
    L1: float = 10.0  # m, disc radius (centre to top/bottom); sets the default inertia
    L2: float = 5.0  # m, centre of gravity to each thruster
    g: float = 9.806  # m/s²
    inertia: float | None = None  # kg m²; None: 0.5 m L1² (= 50)
    y0: float = 60.0  # m, initial height
    u_min: float = 0.0  # N, thrust bounds of the planner and the lander (per thruster)
    u_max: float = 8.0  # N
    y_min: float = 10.0  # m, height constraint of the planner and the lander
    planner_intervals: int = 50  # samples of Ts (10 s at Ts = 0.2)
    lander_horizon: int = 10  # samples of Ts
    state_weight: float = 1.0  # weight on every state error of the lander
    rate_weight: float = 0.1  # Δu weight of the lander's stage j is rate_weight * j
    lander_iterations: int = 0  # extra re-linearisations of the lander QP per sample
    plan_regularisation: float = 1.0  # 1/N, weight towards the vertical landing (docstring)
    plan_max_iter: int = 100  # SCP iterations per planner phase
    plan_tol: float = 1e-6  # convergence: terminal error + height deficit, and the last step (N)
    Ts: float = 0.2  # s, controller sample = output grid (RQ2; the RQ1 script uses 0.1)
    T: float = 15.0  # s, horizon
    substeps: int = 4  # RK4 steps per sample, plant and prediction model
    xpos0_min: float = -5.0  # m, input range (Breach)
    xpos0_max: float = 5.0  # m
    agent_ts: float = 0.2  # s, DRL agent sample time (a multiple of Ts; DRL entries only)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not np.isfinite(value):
                raise ValueError(f"lr-t: {f.name} must be finite, got {value}")
        for name in ("mass", "L1", "L2", "g", "Ts", "T", "plan_tol", "agent_ts"):
            if not getattr(self, name) > 0:
                raise ValueError(f"lr-t: {name} must be positive, got {getattr(self, name)}")
        if self.inertia is not None and not self.inertia > 0:
            raise ValueError(f"lr-t: inertia must be > 0 or None, got {self.inertia}")
        for name in ("planner_intervals", "lander_horizon", "substeps", "plan_max_iter"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"lr-t: {name} must be an integer >= 1, got {value}")
        if not (isinstance(self.lander_iterations, int) and self.lander_iterations >= 0):
            raise ValueError("lr-t: lander_iterations must be an integer >= 0")
        if not 0 <= self.u_min < self.u_max:
            raise ValueError("lr-t: need 0 <= u_min < u_max")
        if self.state_weight < 0 or self.rate_weight <= 0 or self.plan_regularisation < 0:
            raise ValueError("lr-t: need state_weight >= 0, rate_weight > 0, regularisation >= 0")
        if not self.xpos0_min <= self.xpos0_max:
            raise ValueError("lr-t: need xpos0_min <= xpos0_max")

    def model(self) -> F64:
        """``[m, L2, g, I]``, the array the kernels take."""
        inertia = 0.5 * self.mass * self.L1**2 if self.inertia is None else self.inertia
        return np.array([self.mass, self.L2, self.g, inertia])

    def bounds(self) -> F64:
        """``[u_min, u_max, y_min]`` (N, N, m), the constraints of the planner and the lander."""
        return np.array([self.u_min, self.u_max, self.y_min])

    def initial_state(self, xpos0: float) -> F64:
        """``[xpos0, y0, 0, 0, 0, 0]``."""
        return np.array([xpos0, self.y0, 0.0, 0.0, 0.0, 0.0])

    def agent_every(self) -> int:
        """Grid samples per DRL agent sample (``agent_ts / Ts``); ``ValueError`` unless
        ``agent_ts`` is a multiple of ``Ts``."""
        ratio = self.agent_ts / self.Ts
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"lr: agent_ts must be a multiple of Ts, got {self.agent_ts}")
        return round(ratio)


# -- planner cache ----------------------------------------------------------------------------


def solve_plan(params: LRParams, xpos0: float) -> tuple[F64, F64, int, int]:
    """The plan from ``[xpos0, y0, 0, 0, 0, 0]``: ``(states (N + 1, 6), thrusts (N, 2),
    status, iterations)``, cached per ``(params, xpos0)`` (read-only arrays)."""
    return _cached_plan(params, float(xpos0))


@lru_cache(maxsize=4096)
def _cached_plan(params: LRParams, xpos0: float) -> tuple[F64, F64, int, int]:
    p = params
    xs, u, status, iterations = plan(
        p.initial_state(xpos0),
        p.planner_intervals,
        p.Ts,
        p.model(),
        p.bounds(),
        np.array(LANDED),
        p.plan_regularisation,
        p.substeps,
        p.plan_max_iter,
        p.plan_tol,
    )
    xs.setflags(write=False)
    u.setflags(write=False)
    return xs, u, int(status), int(iterations)


# -- lander ------------------------------------------------------------------------------------


@njit(cache=True)
def _lander_qp(x, u_nom, u_prev, ref, model, ts, substeps, weights, bounds, with_rows, active):
    """One LTV QP of the lander around the thrusts ``u_nom`` ``(p, 2)`` from the state ``x``.

    ``ref`` ``(p + 1, 6)``: the references of stages 1..p+1; ``weights`` =
    ``[state_weight, rate_weight]``; ``bounds`` = ``[u_min, u_max, y_min]``; ``active`` the
    solver's warm-start memory (updated). Returns ``(u (p, 2), ok)``.
    """
    p = u_nom.shape[0]
    nz = N_U * p
    w_x, w_r = weights[0], weights[1]
    h = np.zeros((nz, nz))
    f = np.zeros(nz)
    g = np.zeros((N_X, nz))
    g_next = np.zeros((N_X, nz))
    sens = np.empty((N_X, N_X + N_U))
    n_rows = p if with_rows else 0
    a = np.zeros((n_rows, nz))
    b = np.zeros(n_rows)
    xs = x.copy()
    for j in range(p):  # stage j + 2: x = xs_next + g_next (u - u_nom)
        xs = rk4_interval_sens(xs, u_nom[j, 0], u_nom[j, 1], model, ts, substeps, sens)
        for i in range(N_X):
            for c in range(N_U * j):
                s = 0.0
                for r in range(N_X):
                    s += sens[i, r] * g[r, c]
                g_next[i, c] = s
            g_next[i, N_U * j] = sens[i, N_X]
            g_next[i, N_U * j + 1] = sens[i, N_X + 1]
        g, g_next = g_next, g
        ncol = N_U * (j + 1)
        for i in range(N_X):
            e = xs[i] - ref[j + 1, i]
            for c in range(ncol):
                e -= g[i, c] * u_nom[c // N_U, c % N_U]
            for c in range(ncol):
                f[c] += w_x * g[i, c] * e
                for c2 in range(ncol):
                    h[c, c2] += w_x * g[i, c] * g[i, c2]
        if with_rows:  # y >= y_min: -g_y u <= y_nom - g_y u_nom - y_min
            s = xs[1] - bounds[2]
            for c in range(ncol):
                a[j, c] = -g[1, c]
                s -= g[1, c] * u_nom[c // N_U, c % N_U]
            b[j] = s
    for j in range(p):  # 0.1 j |u_j - u_(j-1)|^2 for stages j = 1..p (u_0 = u_prev)
        w = w_r * (j + 1)
        for c in range(N_U):
            i = N_U * j + c
            h[i, i] += w
            if j == 0:
                f[i] -= w * u_prev[c]
            else:
                h[i - N_U, i - N_U] += w
                h[i, i - N_U] -= w
                h[i - N_U, i] -= w
    j0, ok = factor_hessian(h)
    lb = np.full(nz, bounds[0])
    ub = np.full(nz, bounds[1])
    if not ok:
        return u_nom.copy(), False
    z, _, status, _ = solve_qp_factored(j0, f, lb, ub, a, b, active, 20 * nz)
    return z.reshape((p, N_U)), status == QP_OPTIMAL


_KERNEL_ROWS = ("x", "y", "theta", "dx", "dy", "dtheta", "u1", "u2")


@njit(cache=True)
def _closed_loop(x0, plan_x, plan_u, model, ts, substeps, p, weights, bounds, iters, out):
    """One run: writes ``out`` ``(8, n)``, the state and thrusts at each sample."""
    n = out.shape[1]
    last = plan_x.shape[0] - 1
    x = x0.copy()
    u_prev = np.zeros(N_U)
    u_sol = np.empty((p, N_U))
    active = np.zeros(N_U * p + 1, np.int64)
    for j in range(p):
        for c in range(N_U):
            u_sol[j, c] = plan_u[min(j, plan_u.shape[0] - 1), c]
    ref = np.empty((p + 1, N_X))
    for k in range(n):
        for j in range(p + 1):
            ref[j] = plan_x[min(k + j, last)]
        u_nom = u_sol
        if k > 0:
            u_nom = np.empty((p, N_U))
            for j in range(p):
                u_nom[j] = u_sol[min(j + 1, p - 1)]
        for _ in range(iters + 1):
            u_new, ok = _lander_qp(
                x, u_nom, u_prev, ref, model, ts, substeps, weights, bounds, True, active
            )
            if not ok:
                u_new, ok = _lander_qp(
                    x, u_nom, u_prev, ref, model, ts, substeps, weights, bounds, False, active
                )
            if not ok:
                u_new = u_nom.copy()
                break
            u_nom = u_new
        u_sol = u_new
        for i in range(N_X):
            out[i, k] = x[i]
        out[6, k], out[7, k] = u_sol[0, 0], u_sol[0, 1]
        u_prev[0], u_prev[1] = u_sol[0, 0], u_sol[0, 1]
        if k < n - 1:
            x = rk4_interval(x, u_prev[0], u_prev[1], model, ts, substeps)


@njit(cache=True, parallel=True)
def _simulate_batch(x0, plan_x, plan_u, model, ts, substeps, p, weights, bounds, iters, n):
    """Kernel rows ``(8, B, n)`` for ``B`` runs from ``x0`` ``(B, 6)`` with their plans
    ``plan_x`` ``(B, N + 1, 6)``, ``plan_u`` ``(B, N, 2)``."""
    batch = x0.shape[0]
    out = np.empty((len(_KERNEL_ROWS), batch, n))
    for i in prange(batch):
        _closed_loop(
            x0[i],
            plan_x[i],
            plan_u[i],
            model,
            ts,
            substeps,
            p,
            weights,
            bounds,
            iters,
            out[:, i],
        )
    return out


# -- DRL agent ---------------------------------------------------------------------------------

#: Length of the DRL observation (card §6).
N_OBS = 14


@njit(cache=True)
def observe(x: F64, ref: F64, u_prev: F64, obs: F64) -> None:
    """The DRL observation (card §6) into ``obs`` (14,): the planned point ``ref[0:3]``
    (``x_ref, y_ref, theta_ref``), the signed errors ``x - x_ref, y - y_ref, theta -
    theta_ref``, the velocities ``x[3:6]``, the previous action ``u_prev`` (N) and the planned
    velocities ``ref[3:6]``; ``x`` and ``ref`` are states ``[x, y, theta, dx, dy, dtheta]``."""
    for i in range(3):
        obs[i] = ref[i]
        obs[3 + i] = x[i] - ref[i]
        obs[6 + i] = x[3 + i]
        obs[11 + i] = ref[3 + i]
    obs[9], obs[10] = u_prev[0], u_prev[1]


@njit(cache=True)
def _drl_loop(x0, plan_x, model, ts, substeps, net, every, out):
    """One run under the agent ``net`` acting every ``every`` samples: writes ``out``
    ``(8, n)``, the state and the thrusts at each sample (as :func:`_closed_loop`)."""
    n = out.shape[1]
    last = plan_x.shape[0] - 1
    x = x0.copy()
    u = np.zeros(N_U)
    obs = np.empty(N_OBS)
    work = np.empty(2 * net.dims.max())
    act = np.empty(N_U)
    for k in range(n):
        if k % every == 0:
            observe(x, plan_x[min(k, last)], u, obs)
            mlp_act(net, obs, work, act)
            u[0], u[1] = act[0], act[1]
        for i in range(N_X):
            out[i, k] = x[i]
        out[6, k], out[7, k] = u[0], u[1]
        if k < n - 1:
            x = rk4_interval(x, u[0], u[1], model, ts, substeps)


@njit(cache=True, parallel=True)
def _simulate_batch_drl(x0, plan_x, model, ts, substeps, net, every, n):
    """Kernel rows ``(8, B, n)`` for ``B`` runs from ``x0`` ``(B, 6)`` tracking their plans
    ``plan_x`` ``(B, N + 1, 6)`` under the agent ``net`` (an :class:`MLP`)."""
    batch = x0.shape[0]
    out = np.empty((len(_KERNEL_ROWS), batch, n))
    for i in prange(batch):
        _drl_loop(x0[i], plan_x[i], model, ts, substeps, net, every, out[:, i])
    return out


# -- system ------------------------------------------------------------------------------------

OUTPUTS = (
    *_KERNEL_ROWS,
    "x_ref",
    "y_ref",
    "theta_ref",
    "x_error",
    "y_error",
    "theta_error",
    "v",
    "plan_ok",
)


class RocketLanding(GridSystem):
    """The ``lr-t`` closed loop. Input (a constant): ``xpos0`` (m), the initial horizontal
    position; the value at t = 0 is used and a time-varying input is an error.

    Outputs on ``0:Ts:T``: the state ``x``, ``y`` (m), ``theta`` (rad), ``dx``, ``dy`` (m/s),
    ``dtheta`` (rad/s); the lander's thrusts ``u1`` (left), ``u2`` (right) (N, held over the
    sample); the reference ``x_ref``, ``y_ref``, ``theta_ref`` (the plan at sample
    ``min(k, N)``); ``x_error = |x_ref - x|``, ``y_error``, ``theta_error`` likewise; ``v``
    the speed ``sqrt(dx^2 + dy^2)`` (m/s, S5); ``plan_ok`` 1 when the planner converged
    (otherwise 0 and every other output NaN).
    """

    def __init__(self, params: LRParams) -> None:
        p = params
        signals = [InputSignal("xpos0", p.xpos0_min, p.xpos0_max)]
        super().__init__(signals, OUTPUTS, p.T, p.Ts, name="lr-t")
        self.params = p
        self._model = p.model()
        self._weights = np.array([p.state_weight, p.rate_weight])
        self._bounds = p.bounds()

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        if not np.all(np.isfinite(u)):
            raise InputError("lr-t: xpos0 must be finite")
        if np.any(u != u[:, :1, :]):
            raise InputError("lr-t: xpos0 is a constant over the run")
        p = self.params
        xpos0 = u[:, 0, 0]
        plans = [solve_plan(p, x) for x in xpos0]
        plan_x = np.stack([pl[0] for pl in plans])
        plan_u = np.stack([pl[1] for pl in plans])
        ok = np.array([pl[2] == PLAN_CONVERGED for pl in plans])
        x0 = np.stack([p.initial_state(x) for x in xpos0])
        n = self.times.size
        rows = dict(zip(_KERNEL_ROWS, self._kernel(x0, plan_x, plan_u, n), strict=True))
        index = np.minimum(np.arange(n), p.planner_intervals)
        ref = plan_x[:, index, :]  # (B, n, 6)
        result = {
            **rows,
            "x_ref": ref[:, :, 0],
            "y_ref": ref[:, :, 1],
            "theta_ref": ref[:, :, 2],
            "x_error": np.abs(ref[:, :, 0] - rows["x"]),
            "y_error": np.abs(ref[:, :, 1] - rows["y"]),
            "theta_error": np.abs(ref[:, :, 2] - rows["theta"]),
            "v": np.hypot(rows["dx"], rows["dy"]),
        }
        for name in result:
            result[name][~ok] = np.nan
        result["plan_ok"] = np.repeat(ok.astype(np.float64)[:, None], n, axis=1)
        return result

    def _kernel(self, x0: F64, plan_x: F64, plan_u: F64, n: int) -> F64:
        """Kernel rows ``(8, B, n)`` (state, thrusts) of the runs from ``x0`` ``(B, 6)``
        tracking the plans ``plan_x`` ``(B, N + 1, 6)``, ``plan_u`` ``(B, N, 2)``."""
        p = self.params
        return _simulate_batch(
            x0,
            plan_x,
            plan_u,
            self._model,
            p.Ts,
            p.substeps,
            p.lander_horizon,
            self._weights,
            self._bounds,
            p.lander_iterations,
            n,
        )


class RocketLandingDRL(RocketLanding):
    """The LR loop under a trained agent (``lr-ddpg``): the agent's action is the thrusts
    ``u1``, ``u2`` (N), every ``agent_ts``, on the card's observation (:func:`observe`); the
    outputs are those of :class:`RocketLanding` (``u1``, ``u2`` the agent's thrusts)."""

    def __init__(self, params: LRParams, agent_id: str) -> None:
        super().__init__(params)
        self.name = agent_id
        self._every = params.agent_every()
        self.agent, self.agent_info = load_agent(agent_id)
        if self.agent.n_obs != N_OBS or self.agent.n_act != N_U:
            raise ValueError(f"{agent_id}: the agent must map {N_OBS} observations to 2 thrusts")

    def _kernel(self, x0: F64, plan_x: F64, plan_u: F64, n: int) -> F64:
        p = self.params
        return _simulate_batch_drl(
            x0, plan_x, self._model, p.Ts, p.substeps, self.agent, self._every, n
        )


# -- registration ------------------------------------------------------------------------------


def _benchmark(id: str, system: RocketLanding, description: str) -> Benchmark:
    """An LR entry: the RQ2 input and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, Constant()),
        spec_texts={
            "S1": "alw_[14.8,15] (x_error[t] <= 0.5 and y_error[t] <= 0.5)",
            "S1-rq2": "alw_[14.8,15](x_error[t] < 1 and y_error[t] < 1)",
            "S2": "alw_[14.8,15] (x_error[t] == 0 and y_error[t] == 0)",
            "S5": "ev_[0,15] (abs(v[t]) >= 0.1)",
        },
        description=description + _INPUT_TEXT,
        params=system.params,
    )


_INPUT_TEXT = (
    "input: the constant xpos0 in [-5, 5] m (initial state [xpos0, 60, 0, 0, 0, 0]). S1: x and y "
    "errors <= 0.5 on [14.8, 15]; S1-rq2 is the Breach string (< 1), the spec of the paper's "
    "RQ2 table."
)


def make_lr_t(**overrides: Any) -> Benchmark:
    """The ``lr-t`` entry; ``overrides`` replace fields of :class:`LRParams`."""
    p = replace_params(LRParams(), overrides, benchmark="lr-t")
    return _benchmark(
        "lr-t",
        RocketLanding(p),
        "Land a rocket (MathWorks example): a planar 3-DOF rocket with two thrusters "
        "(0..8 N) lands at x = 0, y = 10 under a fuel-optimal planner (50 samples) and an "
        "LTV-QP tracking MPC (horizon 10); ",
    )


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`LRParams`, overridable)."""

    def build(p: LRParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            RocketLandingDRL(p, agent_id),
            "Land a rocket (MathWorks example): a planar 3-DOF rocket with two thrusters "
            f"tracking the fuel-optimal plan (50 samples) under the {algo} agent (thrusts in "
            "[0, 8] N every 0.2 s from the planned point, the errors, the velocities, the "
            "previous thrusts and the planned velocities); ",
        )

    return params_factory(agent_id, LRParams, build)


register("lr-t", make_lr_t)
register_trained({a: _drl_factory(a) for a in ("lr-ddpg",)})
