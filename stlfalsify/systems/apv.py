"""``apv-t``: MathWorks' automatic parking valet under its two-stage NLMPC (APV-T).

Plant. The kinematic bicycle of the rear-axle pose ``X = [x, y, theta]`` (m, m, rad) with
inputs ``U = [v, delta]`` (speed m/s, steering rad), saturated to ``|v| <= 6.5`` and
``|delta| <= pi/4``, wheelbase ``L = 2.8`` m::

    x' = v cos(theta),   y' = v sin(theta),   theta' = v tan(delta) / L

``X(0) = (xpos, ypos, 0)``. The controller holds its move over each 0.1 s sample, so the plant
is advanced by the exact solution for held inputs (a circular arc,
:func:`~stlfalsify.systems.apv_planner.arc_step`): what Simulink's variable-step solver
approximates.

Planner (card §5.1, :mod:`stlfalsify.systems.apv_planner`). The 100-step (10 s) parking
NLMPC with the card's cost to the target ``(36, 45, pi/2)``, the input bounds and the
collision constraints against the card's eight garage boxes (safety distance 0.1 m; ego box
4.7 x 1.8 m, its centre 1.4 m ahead of the rear axle, covered by 3 discs), solved by
sequential convex programming, each subproblem a structured QP solved by a Riccati-based
interior-point method. **Nominal plan** (start (4, 12)): 30 SCP iterations fitting the
card's initial guess (the straight lines through ``midPoint = (4, 34, pi/2)``, collision
rows off), then 300 on the card's cost; computed once per process (about 0.3 s).
**Re-plan per start pose**: 15 SCP iterations on the card's cost warm-started from the
nominal plan (a few ms), cached per ``(xpos, ypos)`` and parameter set; the uncached starts
of a batch are re-planned in parallel.

Tracker (card §5.2). The 10-step NLMPC as a linear time-varying QP, one per sample
(real-time iteration): the moves ``u_0 .. u_8`` (``u_9 = 0``, the terminal equality),
cost ``sum_i |W (X_{k+i} - ref_{k+i})|^2 + sum_i |W_r (u_i - u_{i-1})|^2`` with
``W = diag(1, 1, 3)``, ``W_r = diag(0.1, 0.05)`` (the toolbox squares its weights),
``u_{-1}`` the previous move, ``ref_{k+i}`` the plan at ``min(t + i 0.1, 10)``, the
prediction linearised around the roll-out of the shifted previous solution (at t = 0 the
plan's first moves), bounds ``|v| <= 6.5``, ``|delta| <= pi/4``; solved by
:func:`~stlfalsify.systems.controllers.qp.solve_qp` with its active set kept from step to
step (the previous solution is held if a QP fails).

Outputs: ``x, y, theta`` (the pose), ``v``, ``delta`` (the applied moves), ``x_ref, y_ref,
theta_ref`` (the plan at ``min(t + 0.1, 10)``, the first preview row), ``x_error, y_error,
theta_error`` (``|ref - pose|``, card §2.4).

The artifact's RQ1 and RQ2 always ran the nominal start (4, 12): its falsification wrapper
re-plans into function-local variables that the model never reads (card §2.2, §2.3). This
entry varies ``(xpos, ypos)`` and re-plans per sample, as the search space intends.

DRL controllers (``apv-ddpg``, ``apv-td3``, registered when their weights ship,
:mod:`stlfalsify.systems.agents`): the agent replaces the tracker and follows the same cached
plan on the same plant (:func:`~stlfalsify.systems.apv_planner.arc_step`). Every 0.1 s it
reads the card's observation (:func:`observe`: the signed errors to the first preview row,
the previous action) and its action ``[v, delta]`` in [-6, 6] m/s x [-0.785, 0.785] rad
passes the plant block's saturation (+-6.5 m/s, +-pi/4: inert inside that box). The loop
never stops early (the RQ1 evaluation model's ``isTerminate = 0``; the RQ2 wrapper's stop on
``isdone`` with zero-padded errors is not reproduced). The DRL environment
(:mod:`stlfalsify.rl.envs.apv`) uses the same functions. The DRL entries have the inputs,
outputs and specs of ``apv-t``.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from stlfalsify.errors import InputError
from stlfalsify.signals import Constant, InputSignal, InputSpec
from stlfalsify.systems import apv_planner as planner
from stlfalsify.systems.agents import algorithm_name, load_agent, register_trained
from stlfalsify.systems.base import GridSystem
from stlfalsify.systems.controllers.mlp import mlp_act
from stlfalsify.systems.controllers.qp import QP_OPTIMAL, solve_qp
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)

F64 = NDArray[np.float64]

#: The garage (card §4): axis-aligned boxes ``(size_x, size_y, centre_x, centre_y)``, m.
OBSTACLES = (
    (2.9, 4.8, 23.0, 3.55),  # parked car 1 (bottom)
    (2.9, 4.8, 31.5, 3.55),  # parked car 2 (bottom)
    (2.9, 4.8, 40.5, 3.55),  # parked car 3 (bottom)
    (2.9, 4.8, 23.0, 46.0),  # parked car 4 (top)
    (2.6, 4.8, 27.3, 46.5),  # parked car 5 (top)
    (2.9, 4.8, 53.5, 46.0),  # parked car 6 (top)
    (0.5, 50.0, 0.25, 25.0),  # left border
    (48.0, 13.0, 35.7, 25.0),  # reserved middle area
)


@dataclass(frozen=True)
class APVParams:
    """Parameters of ``apv-t`` (SI units: m, s, rad)."""

    wheelbase: float = 2.8  # m, L
    v_max: float = 6.5  # m/s, speed saturation (plant, planner, tracker)
    steer_max: float = np.pi / 4  # rad, steering saturation
    vehicle_length: float = 4.7  # m, ego box (toolbox default, not in the artifact)
    vehicle_width: float = 1.8  # m
    centre_offset: float = 1.4  # m, box centre ahead of the rear axle (distToCenter)
    safety_distance: float = 0.1  # m, planner clearance to every obstacle
    n_discs: int = 3  # discs covering the ego box in the planner
    target: tuple[float, float, float] = (36.0, 45.0, np.pi / 2)  # parking pose
    midpoint: tuple[float, float, float] = (4.0, 34.0, np.pi / 2)  # the card's initial guess
    nominal_start: tuple[float, float] = (4.0, 12.0)  # m, the artifact's start
    plan_steps: int = 100  # planner horizon (steps of dt)
    guess_iterations: int = 30  # SCP iterations fitting the initial guess (nominal plan)
    nominal_iterations: int = 300  # SCP iterations on the card's cost (nominal plan)
    replan_iterations: int = 15  # SCP iterations per start pose, from the nominal plan
    tracking_horizon: int = 10  # tracker prediction = control horizon (steps)
    output_weights: tuple[float, float, float] = (1.0, 1.0, 3.0)  # on x, y, theta
    rate_weights: tuple[float, float] = (0.1, 0.05)  # on the v and delta moves
    xpos_min: float = 3.0  # m, input ranges (RQ2)
    xpos_max: float = 5.0
    ypos_min: float = 11.0
    ypos_max: float = 13.0
    horizon: float = 12.0  # s
    dt: float = 0.1  # s, controller and planner sample time = output grid

    def __post_init__(self) -> None:
        for name in ("wheelbase", "v_max", "steer_max", "vehicle_length", "vehicle_width", "dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"apv-t: {name} must be positive, got {getattr(self, name)}")
        if not self.steer_max < np.pi / 2:
            raise ValueError("apv-t: steer_max must be below pi/2")
        for name in ("n_discs", "plan_steps", "tracking_horizon"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 2):
                raise ValueError(f"apv-t: {name} must be an integer >= 2, got {value}")
        for name in ("guess_iterations", "nominal_iterations", "replan_iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"apv-t: {name} must be an integer >= 0, got {value}")
        if min(self.output_weights) < 0 or min(self.rate_weights) <= 0:
            raise ValueError("apv-t: output weights must be >= 0 and rate weights > 0")
        for lo, hi in (("xpos_min", "xpos_max"), ("ypos_min", "ypos_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"apv-t: need {lo} <= {hi}")

    def obstacles(self) -> F64:
        """The garage boxes ``(8, 4)``, rows ``[cx, cy, half_x, half_y]`` (m)."""
        return np.array([[cx, cy, sx / 2, sy / 2] for sx, sy, cx, cy in OBSTACLES])

    def u_max(self) -> F64:
        """``[v_max, steer_max]``."""
        return np.array([self.v_max, self.steer_max])

    def planner_key(self) -> tuple:
        """The fields a plan depends on (the plan cache key, with the start pose)."""
        skip = {"tracking_horizon", "output_weights", "rate_weights", "horizon"}
        skip |= {"xpos_min", "xpos_max", "ypos_min", "ypos_max"}
        return tuple(
            v for f, v in zip(fields(self), astuple(self), strict=True) if f.name not in skip
        )


# -- planner --------------------------------------------------------------------------------

#: The card's planner cost (parkNorth): running Q_p, R_p and terminal Q_t, R_t (diagonals).
Q_RUN = 1e-6 * np.array([2.0, 2.0, 0.0])
R_RUN = 1e-4 * np.array([1.0, 15.0])
Q_END = 0.5 * np.array([10.0, 5.0, 20.0])
R_END = 0.1 * np.array([1.0, 2.0])
#: Weights of the fit to the card's initial guess (x, y; the guess's yaw is not kinematic).
Q_GUESS = np.array([1.0, 1.0, 0.1])
TOL = 1e-8  # relative SCP stopping tolerance on the predicted merit decrease


def card_cost(params: APVParams) -> tuple[F64, F64, F64]:
    """``(ref, q, r)`` of :func:`~stlfalsify.systems.apv_planner.plan_cost` for the card's
    cost: target reference ``(N + 1, 3)``, state weights ``(N + 1, 3)``, input weights
    ``(N, 2)``."""
    n = params.plan_steps
    ref = np.tile(np.array(params.target), (n + 1, 1))
    q = np.tile(Q_RUN, (n + 1, 1))
    q[0] = 0.0
    q[n] += Q_END
    r = np.tile(R_RUN, (n, 1))
    r[n - 1] += R_END
    return ref, q, r


def initial_guess(params: APVParams, start: F64) -> F64:
    """The card's initial state guess ``(N + 1, 3)``: straight lines in (x, y, yaw) from
    ``start`` to the midpoint (first half of the steps) and from there to the target."""
    n = params.plan_steps
    half = n // 2
    mid, target = np.array(params.midpoint), np.array(params.target)
    first = np.linspace(start, mid, half + 1)[:-1]
    return np.vstack([first, np.linspace(mid, target, n - half + 1)])


def _scp_args(params: APVParams) -> tuple:
    """The SCP arguments after the cost and before the iteration cap: ``h, wheelbase, u_max,
    offsets, radius, obstacles, margin``."""
    offsets, radius = planner.disc_layout(
        params.vehicle_length, params.vehicle_width, params.centre_offset, params.n_discs
    )
    return (
        params.dt, params.wheelbase, params.u_max(), offsets, radius, params.obstacles(),
        params.safety_distance,
    )  # fmt: skip


_PLANS: dict[tuple, F64] = {}
_MAX_CACHED = 20000


def _plan_key(params: APVParams, xpos: float, ypos: float) -> tuple:
    return (params.planner_key(), float(xpos), float(ypos))


def _store(key: tuple, u: F64) -> F64:
    u.setflags(write=False)
    if len(_PLANS) >= _MAX_CACHED:
        _PLANS.clear()
    _PLANS[key] = u
    return u


def nominal_plan(params: APVParams) -> F64:
    """The nominal plan's inputs ``(N, 2)`` from ``nominal_start`` (cached): fit the card's
    initial guess (collision rows off: the guess is a path, not a plan), then the card's
    problem."""
    x0, y0 = params.nominal_start
    key = _plan_key(params, x0, y0)
    if key in _PLANS:
        return _PLANS[key]
    start = np.array([x0, y0, 0.0])
    n = params.plan_steps
    h, wheelbase, u_max, offsets, radius, obstacles, margin = _scp_args(params)
    guess_q = np.tile(Q_GUESS, (n + 1, 1))
    guess_q[0] = 0.0
    guess_r = np.tile(R_RUN, (n, 1))
    u, _, _ = planner.scp(
        start, np.zeros((n, 2)), initial_guess(params, start), guess_q, guess_r, h, wheelbase,
        u_max, offsets, radius, np.zeros((0, 4)), margin, params.guess_iterations, TOL,
    )  # fmt: skip
    ref, q, r = card_cost(params)
    u, _, _ = planner.scp(start, u, ref, q, r, *_scp_args(params), params.nominal_iterations, TOL)
    return _store(key, u)


def plan_batch(params: APVParams, starts: F64) -> F64:
    """The planned inputs ``(B, N, 2)`` from the start positions ``starts`` (B, 2) (yaw 0):
    cached ones from the cache, the others re-planned from the nominal plan in parallel."""
    keys = [_plan_key(params, x, y) for x, y in starts]
    nominal = nominal_plan(params)
    todo = list(dict.fromkeys(k for k in keys if k not in _PLANS))
    if todo:
        poses = np.array([[k[1], k[2], 0.0] for k in todo])
        ref, q, r = card_cost(params)
        plans = planner.scp_batch(
            poses, nominal, ref, q, r, *_scp_args(params), params.replan_iterations, TOL
        )
        for k, u in zip(todo, plans, strict=True):
            _store(k, u.copy())
    return np.stack([_PLANS[k] for k in keys])


def plan_inputs(params: APVParams, xpos: float, ypos: float) -> F64:
    """The planned inputs ``(N, 2)`` (m/s, rad) from the start pose ``(xpos, ypos, 0)``,
    cached per process (module docstring: nominal plan, re-plans from it)."""
    return plan_batch(params, np.array([[xpos, ypos]], dtype=float))[0]


def plan_states(params: APVParams, xpos: float, ypos: float) -> F64:
    """The planned poses ``(N + 1, 3)`` at ``0, dt, .., N dt`` from ``(xpos, ypos, 0)``."""
    u = plan_inputs(params, xpos, ypos)
    return planner.rollout(np.array([xpos, ypos, 0.0]), u, params.dt, params.wheelbase)


# -- tracker and closed loop ----------------------------------------------------------------

_ROWS = ("x", "y", "theta", "v", "delta", "x_ref", "y_ref", "theta_ref")


@njit(cache=True)
def _tracking_qp(pose, u_bar, refs, u_prev, h, wheelbase, w_out, w_rate):
    """Hessian ``(2 (p - 1),) x 2`` and gradient of the tracker QP in the absolute moves
    ``u_0 .. u_{p-2}`` (``u_{p-1} = 0``), linearised around the roll-out of ``u_bar`` (p, 2)."""
    p = u_bar.shape[0]
    nv = 2 * (p - 1)
    xs, sens = planner.rollout_sensitivities(pose, u_bar, h, wheelbase)
    hess, grad = np.zeros((nv, nv)), np.zeros(nv)
    for i in range(1, p + 1):
        cols = min(2 * i, nv)
        for k in range(3):
            w = w_out[k] ** 2
            e = xs[i, k] - refs[i - 1, k]
            for a in range(cols):
                e -= sens[i, k, a] * u_bar[a // 2, a % 2]
            for a in range(cols):
                sa = sens[i, k, a]
                grad[a] += 2.0 * w * e * sa
                for b in range(cols):
                    hess[a, b] += 2.0 * w * sa * sens[i, k, b]
    for i in range(p - 1):  # rate terms (u_i - u_{i-1})^2, i = 0 .. p - 1, u_{p-1} = 0
        for k in range(2):
            w = w_rate[k] ** 2
            a = 2 * i + k
            hess[a, a] += 4.0 * w  # in its own term and in the next one
            if i == 0:
                grad[a] -= 2.0 * w * u_prev[k]
            else:
                hess[a, a - 2] -= 2.0 * w
                hess[a - 2, a] -= 2.0 * w
    return hess, grad


@njit(cache=True)
def _closed_loop(start, plan_x, plan_u, n, h, wheelbase, u_max, p, w_out, w_rate, out):
    """One run into ``out`` ``(len(_ROWS), n)``: ``n`` samples from the pose ``start`` (3,)
    tracking the plan ``plan_x`` (N + 1, 3), ``plan_u`` (N, 2)."""
    n_plan = plan_u.shape[0]
    nv = 2 * (p - 1)
    pose = start.copy()
    sol = np.zeros((p, 2))
    for i in range(p - 1):
        sol[i] = plan_u[min(i, n_plan - 1)]
    u_bar, refs = np.zeros((p, 2)), np.empty((p, 3))
    u_prev = np.zeros(2)
    lb, ub = np.empty(nv), np.empty(nv)
    for a in range(nv):
        lb[a], ub[a] = -u_max[a % 2], u_max[a % 2]
    active = np.zeros(nv + 1, np.int64)
    empty_a, empty_b = np.zeros((0, nv)), np.zeros(0)
    for k in range(n):
        for i in range(p):
            refs[i] = plan_x[min(k + 1 + i, n_plan)]
            for j in range(2):  # the previous solution shifted by one step (at k = 0: the plan)
                u_bar[i, j] = sol[i, j] if k == 0 else (sol[i + 1, j] if i + 1 < p else 0.0)
        hess, grad = _tracking_qp(pose, u_bar, refs, u_prev, h, wheelbase, w_out, w_rate)
        z, _, status, _ = solve_qp(hess, grad, lb, ub, empty_a, empty_b, active, 200)
        if status == QP_OPTIMAL:
            for i in range(p - 1):
                sol[i, 0], sol[i, 1] = z[2 * i], z[2 * i + 1]
            sol[p - 1] = 0.0
        else:
            active[0] = 0
            sol[:] = u_bar
        v = min(max(sol[0, 0], -u_max[0]), u_max[0])
        delta = min(max(sol[0, 1], -u_max[1]), u_max[1])
        ref = plan_x[min(k + 1, n_plan)]
        out[0, k], out[1, k], out[2, k] = pose[0], pose[1], pose[2]
        out[3, k], out[4, k] = v, delta
        out[5, k], out[6, k], out[7, k] = ref[0], ref[1], ref[2]
        pose[0], pose[1], pose[2] = planner.arc_step(
            pose[0], pose[1], pose[2], v, delta, h, wheelbase
        )
        u_prev[0], u_prev[1] = v, delta


@njit(cache=True, parallel=True)
def _simulate_batch(starts, plans_x, plans_u, n, h, wheelbase, u_max, p, w_out, w_rate):
    """Kernel outputs ``(len(_ROWS), B, n)`` of ``B`` runs."""
    batch = starts.shape[0]
    out = np.empty((len(_ROWS), batch, n))
    for b in prange(batch):
        _closed_loop(
            starts[b], plans_x[b], plans_u[b], n, h, wheelbase, u_max, p, w_out, w_rate, out[:, b]
        )
    return out


# -- DRL agent ------------------------------------------------------------------------------

#: Length of the DRL observation (card §6.1).
N_OBS = 5


@njit(cache=True)
def observe(pose: F64, ref: F64, u_prev: F64, obs: F64) -> None:
    """The DRL observation (card §6.1) into ``obs`` (5,): the signed errors ``ref - pose``
    (m, m, rad; ``ref`` the first preview row, the plan at ``min(t + dt, 10)``) and the
    previous action ``u_prev`` = ``[v, delta]`` (m/s, rad)."""
    for i in range(3):
        obs[i] = ref[i] - pose[i]
    obs[3], obs[4] = u_prev[0], u_prev[1]


@njit(cache=True)
def saturate(action: F64, u_max: F64) -> tuple[float, float]:
    """The plant block's saturation of ``action`` = ``[v, delta]`` to ``|v| <= u_max[0]``,
    ``|delta| <= u_max[1]``."""
    v = min(max(action[0], -u_max[0]), u_max[0])
    delta = min(max(action[1], -u_max[1]), u_max[1])
    return v, delta


@njit(cache=True)
def _drl_loop(start, plan_x, n, h, wheelbase, u_max, net, out):
    """One run into ``out`` ``(len(_ROWS), n)`` under the agent ``net`` acting every sample,
    from the pose ``start`` (3,) along the plan ``plan_x`` (N + 1, 3)."""
    n_plan = plan_x.shape[0] - 1
    pose = start.copy()
    act = np.zeros(2)
    obs = np.empty(N_OBS)
    work = np.empty(2 * net.dims.max())
    for k in range(n):
        ref = plan_x[min(k + 1, n_plan)]
        observe(pose, ref, act, obs)
        mlp_act(net, obs, work, act)
        v, delta = saturate(act, u_max)
        out[0, k], out[1, k], out[2, k] = pose[0], pose[1], pose[2]
        out[3, k], out[4, k] = v, delta
        out[5, k], out[6, k], out[7, k] = ref[0], ref[1], ref[2]
        pose[0], pose[1], pose[2] = planner.arc_step(
            pose[0], pose[1], pose[2], v, delta, h, wheelbase
        )


@njit(cache=True, parallel=True)
def _simulate_batch_drl(starts, plans_x, n, h, wheelbase, u_max, net):
    """Kernel outputs ``(len(_ROWS), B, n)`` of ``B`` runs under the agent ``net`` (an
    :class:`~stlfalsify.systems.controllers.mlp.MLP`)."""
    batch = starts.shape[0]
    out = np.empty((len(_ROWS), batch, n))
    for b in prange(batch):
        _drl_loop(starts[b], plans_x[b], n, h, wheelbase, u_max, net, out[:, b])
    return out


OUTPUTS = (*_ROWS, "x_error", "y_error", "theta_error")


class ParkingValet(GridSystem):
    """The ``apv-t`` closed loop. Inputs (constants): ``xpos``, ``ypos`` (m), the start of the
    rear axle (yaw 0); the value at t = 0 is used and a time-varying input is an error.

    Outputs (on the grid): the pose ``x``, ``y`` (m), ``theta`` (rad); the applied moves ``v``
    (m/s), ``delta`` (rad), held over the sample; the reference ``x_ref``, ``y_ref``,
    ``theta_ref`` (the plan at ``min(t + dt, 10)``) and the absolute errors ``x_error``,
    ``y_error`` (m), ``theta_error`` (rad).
    """

    def __init__(self, params: APVParams) -> None:
        p = params
        signals = [
            InputSignal("xpos", p.xpos_min, p.xpos_max),
            InputSignal("ypos", p.ypos_min, p.ypos_max),
        ]
        super().__init__(signals, OUTPUTS, p.horizon, p.dt, name="apv-t")
        self.params = p

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        if not np.all(np.isfinite(u)):
            raise InputError("apv-t: xpos and ypos must be finite")
        if np.any(u != u[:, :1, :]):
            raise InputError("apv-t: xpos and ypos are constants over the run")
        p = self.params
        starts = np.zeros((u.shape[0], 3))
        starts[:, :2] = u[:, 0, :]
        plans_u = plan_batch(p, starts[:, :2])
        plans_x = np.stack(
            [
                planner.rollout(s, pu, p.dt, p.wheelbase)
                for s, pu in zip(starts, plans_u, strict=True)
            ]
        )
        rows = dict(zip(_ROWS, self._kernel(starts, plans_x, plans_u), strict=True))
        return {
            **rows,
            "x_error": np.abs(rows["x_ref"] - rows["x"]),
            "y_error": np.abs(rows["y_ref"] - rows["y"]),
            "theta_error": np.abs(rows["theta_ref"] - rows["theta"]),
        }

    def _kernel(self, starts: F64, plans_x: F64, plans_u: F64) -> F64:
        """Kernel rows ``(len(_ROWS), B, n)`` of the runs from ``starts`` ``(B, 3)`` along
        the plans ``plans_x`` ``(B, N + 1, 3)``, ``plans_u`` ``(B, N, 2)``."""
        p = self.params
        return _simulate_batch(
            starts,
            plans_x,
            plans_u,
            self.times.size,
            p.dt,
            p.wheelbase,
            p.u_max(),
            p.tracking_horizon,
            np.array(p.output_weights),
            np.array(p.rate_weights),
        )


class ParkingValetDRL(ParkingValet):
    """The APV loop under a trained agent (``apv-ddpg``, ``apv-td3``): the agent's action is
    ``[v, delta]`` every ``dt`` on the card's observation (:func:`observe`), saturated by the
    plant block; the outputs are those of :class:`ParkingValet` (``v``, ``delta`` the
    saturated action)."""

    def __init__(self, params: APVParams, agent_id: str) -> None:
        super().__init__(params)
        self.name = agent_id
        self.agent, self.agent_info = load_agent(agent_id)
        if self.agent.n_obs != N_OBS or self.agent.n_act != 2:
            raise ValueError(f"{agent_id}: the agent must map {N_OBS} observations to [v, delta]")

    def _kernel(self, starts: F64, plans_x: F64, plans_u: F64) -> F64:
        p = self.params
        return _simulate_batch_drl(
            starts, plans_x, self.times.size, p.dt, p.wheelbase, p.u_max(), self.agent
        )


# -- registration ---------------------------------------------------------------------------


def _benchmark(id: str, system: ParkingValet, description: str) -> Benchmark:
    """An APV entry: the RQ2 inputs and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, Constant()),
        spec_texts={
            "S1": "alw_[0,12] (x_error[t] <= 1)",
            "S1-rq2": "alw_[0,12](x_error[t] < 1 and y_error[t] < 1)",
            "S2": "alw_[0,12] (abs(x_error[t]) == 0 and abs(y_error[t]) == 0)",
            "S3": "ev_[0,12] alw_[0,10] (x_error[t] <= 0.5)",
            "S4": "phi3 := x_error[t] <= 0.5; alw_[0,12] (not phi3 => ev_[0,1] phi3)",
            "S5": "ev_[0,12] (abs(v[t]) >= 0.1)",
        },
        description=description + _INPUT_TEXT,
        params=system.params,
    )


_INPUT_TEXT = (
    "inputs: the constant start xpos in [3, 5] m, ypos in [11, 13] m (re-planned per start). "
    "S1: x_error <= 1 on [0, 12]; S1-rq2 is the Breach string (x and y errors < 1), the spec "
    "behind the paper's RQ2 table."
)


def make_apv_t(**overrides: Any) -> Benchmark:
    """The ``apv-t`` entry; ``overrides`` replace fields of :class:`APVParams`."""
    p = replace_params(APVParams(), overrides, benchmark="apv-t")
    return _benchmark(
        "apv-t",
        ParkingValet(p),
        "Automatic parking valet (MathWorks example): an offline 100-step NLMPC plan "
        "(SCP, collision-free in the garage) tracked by a 10-step LTV-MPC (real-time "
        "iteration) on a kinematic bicycle; ",
    )


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`APVParams`, overridable)."""

    def build(p: APVParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            ParkingValetDRL(p, agent_id),
            "Automatic parking valet (MathWorks example): an offline 100-step NLMPC plan "
            f"(SCP, collision-free in the garage) tracked by the {algo} agent (speed in "
            "[-6, 6] m/s and steering in [-0.785, 0.785] rad every 0.1 s from the signed pose "
            "errors and the previous action) on a kinematic bicycle; ",
        )

    return params_factory(agent_id, APVParams, build)


register("apv-t", make_apv_t)
register_trained({a: _drl_factory(a) for a in ("apv-ddpg", "apv-td3")})
