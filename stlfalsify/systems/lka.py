"""``lka-t``: MathWorks' lane keeping assist under its adaptive MPC on the steering (LKA).

Plant. A car at constant longitudinal speed ``Vx`` (m/s) on a road of curvature ``rho(t)``
(1/m); linear bicycle model and lane-error kinematics, state
``x = [Vy, r, e1, e2]`` (lateral velocity m/s, yaw rate rad/s, lateral deviation m,
relative yaw angle rad), input the front steering angle ``delta`` (rad)::

    Vy' = -(2Cf + 2Cr)/(m Vx) Vy + (-Vx - (2Cf lf - 2Cr lr)/(m Vx)) r + 2Cf/m delta
    r'  = -(2Cf lf - 2Cr lr)/(Iz Vx) Vy - (2Cf lf^2 + 2Cr lr^2)/(Iz Vx) r + 2Cf lf/Iz delta
    e1' = Vx e2 + Vy
    e2' = r - Vx rho

``Vy(0) = r(0) = 0``, ``e1(0) = e1_initial``, ``e2(0) = e2_initial``. ``delta`` and ``rho``
are piecewise constant over each 0.1 s controller sample (the MPC and the curvature
previewer are discrete), so the plant is advanced by its exact zero-order-hold
discretisation: the exact solution of the continuous model that Simulink integrates with a
0.01 s fixed step.

Road. The example's double lane change (``getCurvature``): ``X = V t``,
``Y = 4.05 (1 + tanh z1) - 5.7 (1 + tanh z2)``, ``z1 = 2.4/50 (X - 27.19) - 1.2``,
``z2 = 2.4/43.9 (X - 56.46) - 1.2``, ``rho = X' Y'' / (X'^2 + Y'^2)^1.5`` with the time
derivatives from central differences at 0.1 s (one-sided at the ends, MATLAB ``gradient``)
(:func:`road_curvature`). **The profile is computed at ``V = curvature_speed = 15`` m/s for
every run** (default): every artifact script computes ``md`` once at ``Vx = 15`` in the base
workspace, and the wrappers that change ``Vx`` recompute it only as a local variable that
the model does not read. ``curvature_speed=None`` recomputes it at each run's ``Vx`` (what
the wrappers appear to intend).

Controller: the ``Lane Keeping Assist System`` block, an adaptive MPC whose prediction
model is the plant above re-built from the measured ``Vx``. ``Vx`` is constant within a run,
so the adaptive MPC is an LTI MPC per run. Its model (ZOH), condensed QP and Kalman gain are
**built inside the compiled kernel, once per simulation** (:func:`controller`, about 25 µs;
building a :class:`~stlfalsify.systems.controllers.mpc.LinearMPC` per run in Python takes
6.6 ms), and every step calls :func:`~stlfalsify.systems.controllers.qp.solve_qp_factored`
directly with ``mpc_step``'s update (the last move is held if the QP fails). The condensed
arrays are those of ``LinearMPC`` for the same model (checked in the tests); calling the
solver directly instead of ``mpc_step`` / ``mpc_correct`` / ``mpc_predict`` saves a level of
numba compilation (each level recompiles the QP solver it links in).

* model: ZOH of the plant at ``dt = 0.1`` s with inputs ``[delta, rho]``; ``delta`` the MV,
  ``rho`` a measured disturbance previewed over the horizon, ``rho(k) .. rho(k+p)``, aligned
  with the plant (the last road sample held beyond 15 s); outputs ``e1``, ``e2``, both
  measured, reference 0;
* horizon ``p = 10`` (the block's PredictionHorizon), **control horizon 2** (MATLAB's
  default; the block's is not in the artifact);
* **weights 1 on e1 and e2, 0.1 on the steering rate, 0 on the steering** (MATLAB's
  defaults; how the block's ControllerBehavior = 0.5 maps to weights is toolbox code that
  is not in the artifact); hard steering bounds ``[steering_min, steering_max]`` = ±0.26 rad
  (the RQ2-T models; the RQ1 evaluation model has ±0.5);
* **estimator** ``"kalman"`` (default): the toolbox's built-in steady-state Kalman filter,
  current form, started from the nominal state 0, with its output-disturbance rule, which
  adds an integrator on ``e2`` only (one on ``e1`` would be unobservable: ``e1`` feeds no
  other state) for every ``Vx > 0``; the adaptive MPC's time-varying filter equals the
  static one when the model does not change within the run. The filter is designed for
  unit white noise on the steering **and the curvature** channels (plus the integrator and
  the measurements). ``"kalman-mv"`` drops the curvature channel (``LinearMPC``'s reading of
  the toolbox default) and ``"full-state"`` feeds the plant state (custom estimation).

The estimator decides where the loop fails, because the controller state starts at 0 while
the car starts at ``e1(0)``, ``e2(0)``. With ``"kalman-mv"`` the first correction puts much of
a measured ``e1(0)`` into ``Vy`` and the first moves can steer the wrong way: 2.3 % of the
RQ2 box falsifies ``S1`` (every tool finds it in 16-70 runs, easier than the paper). With
noise on the curvature channel the first correction recovers ``e1`` and ``e2`` almost exactly,
only starts far off the centre line heading outward at ``Vx`` above about 22 m/s fail
(0.06 % of the box; ``"full-state"`` 0.05 %), and the four tools' failure rates and run
counts come within about 30 % of the paper's Table 3; hence the default. Which noise channels the
toolbox really uses is not in the available material.

The Kalman Riccati equation is solved by the structure-preserving doubling algorithm and the
ZOH uses a Taylor scaling-and-squaring matrix exponential (both checked against scipy in the
tests).

DRL loops (``lka-ddpg``, ``lka-ppo``, ``lka-a2c``, ``lka-sac``, registered when their weights
ship, :class:`LaneKeepingDRL`): the agent acts every 0.1 s on the card's observation
``[int e1 dt, e1, int e2 dt, e2, e1', e2']`` (:func:`drl_observation`: Forward-Euler
integrals, the continuous lane-error rates at the sample) and its steering passes the RL
model's saturation ``[-0.5, 0.5]`` rad; plant, road, inputs, outputs and specs are those of
``lka-t``. The MPC loop, the DRL kernel and the training environment
(:mod:`stlfalsify.rl.envs.lka`) advance the plant with the same compiled functions
(:func:`discretize`, :func:`advance`).

Requirements: paper Table 2 with ``error1 = e1`` and ``error2 = e2``: ``S1``, ``S2`` (a metric:
robustness = minus the largest error), ``S3`` (inner window truncated at 15 s, the monitor's
default), ``S4`` (``phi3 = |e1| <= 0.5``), ``S5`` on ``v``, which the artifact never defines; it
is the longitudinal speed here (``v = Vx >= 10``), so ``S5`` holds for every input, as the
reference card notes. ``S1-rq2`` is the Breach script's string verbatim (strict ``< 0.85``
on ``lateral_deviation``; S-TaLiRo's ``p1 /\\ p2`` is the same with ``<=``), the spec behind
the paper's RQ2 table; ``S1-rq1`` is the RQ1 script's window (samples from t = 0.9 s).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from stlfalsify.errors import InputError
from stlfalsify.signals import Constant, InputSignal, InputSpec
from stlfalsify.systems.agents import algorithm_name, load_agent, register_trained
from stlfalsify.systems.base import GridSystem
from stlfalsify.systems.controllers.mlp import mlp_act
from stlfalsify.systems.controllers.qp import (
    QP_INFEASIBLE,
    QP_OPTIMAL,
    factor_hessian,
    solve_qp_factored,
)
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)

F64 = NDArray[np.float64]

#: State estimation of the MPC: the built-in Kalman filter with unit noise on the steering
#: and the curvature channels (default), on the steering only, or the plant state itself.
ESTIMATORS = ("kalman", "kalman-mv", "full-state")


@dataclass(frozen=True)
class LKAParams:
    """Parameters of ``lka-t`` (SI units: kg, m, s, rad, N)."""

    mass: float = 1575.0  # kg, m
    yaw_inertia: float = 2875.0  # kg m², I_z
    lf: float = 1.2  # m, centre of gravity to front axle
    lr: float = 1.6  # m, centre of gravity to rear axle
    cf: float = 19000.0  # N/rad, front cornering stiffness C_f (the model uses 2 C_f)
    cr: float = 33000.0  # N/rad, rear cornering stiffness C_r
    prediction_horizon: int = 10  # steps of dt
    control_horizon: int = 2  # moves (the last one held to the horizon end)
    weight_e1: float = 1.0  # 1/m, output weight on e1
    weight_e2: float = 1.0  # 1/rad, output weight on e2
    weight_rate: float = 0.1  # 1/rad, weight on the steering change per step
    steering_min: float = -0.26  # rad, MPC steering bounds (RQ1 evaluation model: -0.5)
    steering_max: float = 0.26  # rad (RQ1 evaluation model: 0.5)
    estimator: str = "kalman"  # "kalman", "kalman-mv" or "full-state" (module docstring)
    curvature_speed: float | None = 15.0  # m/s, speed of the road profile; None: each Vx
    vx_min: float = 10.0  # m/s, input ranges (RQ2; RQ1 draws Vx from [10, 30])
    vx_max: float = 25.0  # m/s
    e1_min: float = -0.5  # m
    e1_max: float = 0.5  # m
    e2_min: float = -0.1  # rad
    e2_max: float = 0.1  # rad
    horizon: float = 15.0  # s
    dt: float = 0.1  # s, controller sample time = output grid = curvature sample step

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not np.isfinite(value):
                raise ValueError(f"lka-t: {f.name} must be finite, got {value}")
        for name in ("mass", "yaw_inertia", "lf", "lr", "cf", "cr", "vx_min", "dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"lka-t: {name} must be positive, got {getattr(self, name)}")
        if self.curvature_speed is not None and not self.curvature_speed > 0:
            raise ValueError(
                f"lka-t: curvature_speed must be > 0 or None, got {self.curvature_speed}"
            )
        p, m = self.prediction_horizon, self.control_horizon
        if not (isinstance(p, int) and isinstance(m, int) and 1 <= m <= p):
            raise ValueError(
                f"lka-t: need integers 1 <= control_horizon <= prediction_horizon, got {m}, {p}"
            )
        if min(self.weight_e1, self.weight_e2) < 0 or not self.weight_rate > 0:
            raise ValueError("lka-t: output weights must be >= 0 and weight_rate > 0")
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"lka-t: estimator must be one of {ESTIMATORS}, got {self.estimator!r}"
            )
        if not self.steering_min < self.steering_max:
            raise ValueError("lka-t: need steering_min < steering_max")
        for lo, hi in (("vx_min", "vx_max"), ("e1_min", "e1_max"), ("e2_min", "e2_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"lka-t: need {lo} <= {hi}")

    def vehicle(self) -> F64:
        """``[m, I_z, l_f, l_r, C_f, C_r]``, the array the kernels take."""
        return np.array([self.mass, self.yaw_inertia, self.lf, self.lr, self.cf, self.cr])

    def controller(self) -> F64:
        """``[weight_e1, weight_e2, weight_rate, steering_min, steering_max, md_noise]`` for
        the kernels; ``md_noise`` 1 puts the Kalman design's unit noise on the curvature
        channel too (``estimator="kalman"``), 0 on the steering channel only."""
        md_noise = 1.0 if self.estimator == "kalman" else 0.0
        return np.array(
            [
                self.weight_e1,
                self.weight_e2,
                self.weight_rate,
                self.steering_min,
                self.steering_max,
                md_noise,
            ]
        )


# -- road ---------------------------------------------------------------------------------


def road_curvature(speed: ArrayLike, times: ArrayLike, dt: float = 0.1) -> F64:
    """Curvature (1/m) of the double lane change driven at ``speed`` (m/s), on ``times`` (s).

    ``speed`` scalar or ``(B,)``; returns ``(n,)`` or ``(B, n)``. MATLAB's ``getCurvature``:
    time derivatives by ``gradient(., dt)`` (central inside, one-sided at the ends).
    """
    v = np.asarray(speed, dtype=np.float64)
    x = v[..., None] * np.asarray(times, dtype=np.float64)
    z1 = 2.4 / 50.0 * (x - 27.19) - 1.2
    z2 = 2.4 / 43.9 * (x - 56.46) - 1.2
    y = 4.05 * (1.0 + np.tanh(z1)) - 5.7 * (1.0 + np.tanh(z2))
    dx = np.gradient(x, dt, axis=-1)
    dy = np.gradient(y, dt, axis=-1)
    ddy = np.gradient(dy, dt, axis=-1)
    return dx * ddy / (dx**2 + dy**2) ** 1.5


# -- small dense linear algebra (plain loops: quick to compile, quick at these sizes) ------


@njit(cache=True)
def _matmul(a, b):
    """``a @ b`` for 2-D arrays, as a new C-contiguous array."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(b.shape[1]):
                    out[i, j] += aik * b[k, j]
    return out


@njit(cache=True)
def _transpose(a):
    """``a.T`` as a new C-contiguous array."""
    out = np.empty((a.shape[1], a.shape[0]))
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[j, i] = a[i, j]
    return out


@njit(cache=True)
def _solve(a, b):
    """``a^-1 b`` (``a`` square, ``b`` 2-D) by Gaussian elimination with partial pivoting."""
    n, nb = a.shape[0], b.shape[1]
    lu, x = a.copy(), b.copy()
    for col in range(n):
        piv = col
        for i in range(col + 1, n):
            if abs(lu[i, col]) > abs(lu[piv, col]):
                piv = i
        for j in range(n):
            lu[col, j], lu[piv, j] = lu[piv, j], lu[col, j]
        for j in range(nb):
            x[col, j], x[piv, j] = x[piv, j], x[col, j]
        for i in range(col + 1, n):
            f = lu[i, col] / lu[col, col]
            for j in range(col, n):
                lu[i, j] -= f * lu[col, j]
            for j in range(nb):
                x[i, j] -= f * x[col, j]
    for i in range(n - 1, -1, -1):
        for j in range(nb):
            s = x[i, j]
            for k in range(i + 1, n):
                s -= lu[i, k] * x[k, j]
            x[i, j] = s / lu[i, i]
    return x


@njit(cache=True)
def _expm(mat):
    """Matrix exponential: Taylor series of order 18 after scaling to 1-norm <= 0.5."""
    n = mat.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(mat[i, j])
        norm = max(norm, col)
    squarings = 0
    while norm > 0.5:
        norm *= 0.5
        squarings += 1
    x = mat / 2.0**squarings
    term = np.eye(n)
    out = np.eye(n)
    for k in range(1, 19):
        term = _matmul(term, x)
        for i in range(n):
            for j in range(n):
                term[i, j] /= k
                out[i, j] += term[i, j]
    for _ in range(squarings):
        out = _matmul(out, out)
    return out


# -- plant ----------------------------------------------------------------------------------

_M, _IZ, _LF, _LR, _CF, _CR = range(6)
X_VY, X_R, X_E1, X_E2 = range(4)  # plant state indices
N_X = 4


@njit(cache=True)
def lateral_model(vx, vehicle):
    """Continuous ``(A (4, 4), B (4, 2))`` at speed ``vx`` (m/s); inputs ``[delta, rho]``."""
    m, iz, lf, lr = vehicle[_M], vehicle[_IZ], vehicle[_LF], vehicle[_LR]
    cf, cr = vehicle[_CF], vehicle[_CR]
    a = np.zeros((N_X, N_X))
    b = np.zeros((N_X, 2))
    a[X_VY, X_VY] = -(2 * cf + 2 * cr) / (m * vx)
    a[X_VY, X_R] = -vx - (2 * cf * lf - 2 * cr * lr) / (m * vx)
    a[X_R, X_VY] = -(2 * cf * lf - 2 * cr * lr) / (iz * vx)
    a[X_R, X_R] = -(2 * cf * lf**2 + 2 * cr * lr**2) / (iz * vx)
    a[X_E1, X_VY] = 1.0
    a[X_E1, X_E2] = vx
    a[X_E2, X_R] = 1.0
    b[X_VY, 0] = 2 * cf / m
    b[X_R, 0] = 2 * cf * lf / iz
    b[X_E2, 1] = -vx
    return a, b


@njit(cache=True)
def discretize(vx, vehicle, dt):
    """Exact zero-order-hold discretisation of :func:`lateral_model` at ``dt`` (s):
    ``(ad (4, 4), bd (4, 1) steering column, bvd (4, 1) curvature column)``."""
    a, b = lateral_model(vx, vehicle)
    aug = np.zeros((N_X + 2, N_X + 2))
    for i in range(N_X):
        for j in range(N_X):
            aug[i, j] = a[i, j] * dt
        aug[i, N_X], aug[i, N_X + 1] = b[i, 0] * dt, b[i, 1] * dt
    e = _expm(aug)
    ad, bd, bvd = np.empty((N_X, N_X)), np.empty((N_X, 1)), np.empty((N_X, 1))
    for i in range(N_X):
        for j in range(N_X):
            ad[i, j] = e[i, j]
        bd[i, 0], bvd[i, 0] = e[i, N_X], e[i, N_X + 1]
    return ad, bd, bvd


@njit(cache=True)
def advance(ad, bd, bvd, x, delta, rho, x_next):
    """One sample of the ZOH plant: ``x_next[:4] = ad x[:4] + bd delta + bvd rho`` with the
    steering ``delta`` (rad) and the curvature ``rho`` (1/m) held over it.

    The closed loops (plant and MPC prediction), the DRL kernel and the DRL environment
    (:mod:`stlfalsify.rl.envs.lka`) share it; entries of ``x`` beyond 4 are not read.
    """
    for i in range(N_X):
        s = bd[i, 0] * delta + bvd[i, 0] * rho
        for j in range(N_X):
            s += ad[i, j] * x[j]
        x_next[i] = s


@njit(cache=True)
def lane_rates(vx, x, rho):
    """``(e1', e2')`` of the state ``x`` at curvature ``rho``: ``Vx e2 + Vy`` (m/s) and
    ``r - Vx rho`` (rad/s), the continuous derivatives the DRL observation reads (the
    ``e1``, ``e2`` rows of :func:`lateral_model`, which have no steering term)."""
    return vx * x[X_E2] + x[X_VY], x[X_R] - vx * rho


# -- controller -----------------------------------------------------------------------------

_W_E1, _W_E2, _W_RATE, _U_MIN, _U_MAX, _MD_NOISE = range(6)
N_STATE = N_X + 1  # controller state [x; d], one output-disturbance integrator (on e2)


class Controller(NamedTuple):
    """The adaptive MPC of one run (one speed), as the kernel uses it.

    ZOH plant ``x(k+1) = ad x + bd delta + bvd rho``; condensed QP over the ``m`` moves ``z``:
    ``min 0.5 z' H z + f' z`` s.t. ``a_in z <= b``, with ``H = L L'``, ``j0 = L^-T``,
    ``f = f_x xc + f_u delta(k-1) + f_v [rho(k) .. rho(k+p)]`` and
    ``b = b_0 + b_u delta(k-1)`` (:class:`~stlfalsify.systems.controllers.mpc.LinearMPC`'s
    ``MPCData`` fields of the same names); ``m_est`` the current-form Kalman gain (5, 2).
    """

    ad: F64  # (4, 4)
    bd: F64  # (4, 1) steering column
    bvd: F64  # (4, 1) curvature column
    j0: F64  # (m, m)
    f_x: F64  # (m, 5)
    f_u: F64  # (m, 1)
    f_v: F64  # (m, p + 1)
    a_in: F64  # (2 m, m)
    b_0: F64  # (2 m,)
    b_u: F64  # (2 m, 1)
    m_est: F64  # (5, 2)


@njit(cache=True)
def kalman_gain(ad, bd, bvd, md_noise):
    """Current-form Kalman gain ``M`` (5, 2) of the ZOH plant ``(ad, bd, bvd)`` with an
    integrator on ``e2``, designed for unit white noise on the steering channel (``bd``), on
    the curvature channel (``bvd``, scaled by ``md_noise``: 1 or 0), on the integrator input
    and on each measured output. ``md_noise = 0`` is ``LinearMPC``'s design.

    The filter Riccati equation ``P = A P A' - A P C' (C P C' + I)^-1 C P A' + Q`` is solved
    by the structure-preserving doubling algorithm (quadratic convergence).
    """
    a = np.eye(N_STATE)
    g = np.zeros((N_STATE, 3))  # noise input matrix: steering, integrator, curvature
    for i in range(N_X):
        for j in range(N_X):
            a[i, j] = ad[i, j]
        g[i, 0], g[i, 2] = bd[i, 0], md_noise * bvd[i, 0]
    g[N_X, 1] = 1.0
    c = np.zeros((2, N_STATE))
    c[0, X_E1] = 1.0
    c[1, X_E2] = 1.0
    c[1, N_X] = 1.0
    ak, gk, hk = _transpose(a), _matmul(_transpose(c), c), _matmul(g, _transpose(g))
    for _ in range(100):
        w = _matmul(gk, hk)
        for i in range(N_STATE):
            w[i, i] += 1.0
        w_a, w_g, akt = _solve(w, ak), _solve(w, gk), _transpose(ak)
        dh, dg = _matmul(_matmul(akt, hk), w_a), _matmul(_matmul(ak, w_g), akt)
        change, size = 0.0, 0.0
        for i in range(N_STATE):
            for j in range(N_STATE):
                hk[i, j] += dh[i, j]
                gk[i, j] += dg[i, j]
                change, size = max(change, abs(dh[i, j])), max(size, abs(hk[i, j]))
        ak = _matmul(ak, w_a)
        if change <= 1e-14 * (1.0 + size):
            break
    cp = _matmul(c, hk)
    s = _matmul(cp, _transpose(c))
    for i in range(2):
        s[i, i] += 1.0
    return _transpose(_solve(s, cp))  # M = P C' S^-1 with S = C P C' + I symmetric


@njit(cache=True)
def controller(vx, vehicle, dt, p, m, ctl):
    """The :class:`Controller` at speed ``vx`` (m/s): the ZOH plant (:func:`discretize`) at
    ``dt`` (s), ``p`` prediction and ``m`` control horizon (steps), ``ctl`` from
    :meth:`LKAParams.controller`.

    Outputs ``y = [e1, e2]`` with reference 0, one measured disturbance (the curvature),
    hard steering bounds only: the arrays of ``LinearMPC(ad, bd, C, Bv=bvd, horizon=p,
    control_horizon=m, output_weights=[w1, w2], rate_weights=w_rate, u_min=..., u_max=...)``.
    """
    ad, bd, bvd = discretize(vx, vehicle, dt)
    cab = np.zeros((p, 2))  # C A^j B and C A^j Bv, j = 0 .. p-1: the Markov parameters
    cabv = np.zeros((p, 2))
    s_x = np.zeros((2 * p, N_STATE))  # y(k+i) = [C A^i, E] xc + ..., rows 2 (i-1), 2 i - 1
    power, apb, apbv = np.eye(N_X), bd.copy(), bvd.copy()
    for j in range(p):
        cab[j, 0], cab[j, 1] = apb[X_E1, 0], apb[X_E2, 0]
        cabv[j, 0], cabv[j, 1] = apbv[X_E1, 0], apbv[X_E2, 0]
        apb, apbv, power = _matmul(ad, apb), _matmul(ad, apbv), _matmul(ad, power)
        for col in range(N_X):
            s_x[2 * j, col], s_x[2 * j + 1, col] = power[X_E1, col], power[X_E2, col]
        s_x[2 * j + 1, N_X] = 1.0  # the integrator adds to e2
    g = np.zeros((2 * p, m))  # from the moves z (u(k+j) = u(k-1) + the moves up to j)
    s_u = np.zeros((2 * p, 1))  # from u(k-1)
    s_v = np.zeros((2 * p, p + 1))  # from rho(k) .. rho(k+p)
    for i in range(1, p + 1):
        for j in range(i):
            for out in range(2):
                row, markov = 2 * (i - 1) + out, cab[i - 1 - j, out]
                s_u[row, 0] += markov
                s_v[row, j] = cabv[i - 1 - j, out]
                for blk in range(min(j, m - 1) + 1):
                    g[row, blk] += markov
    gq = np.empty((m, 2 * p))  # 2 g' Qy
    for row in range(2 * p):
        weight = ctl[_W_E1] if row % 2 == 0 else ctl[_W_E2]
        for blk in range(m):
            gq[blk, row] = 2.0 * weight**2 * g[row, blk]
    h = _matmul(gq, g)
    for blk in range(m):
        h[blk, blk] += 2.0 * ctl[_W_RATE] ** 2
    j0, _ = factor_hessian(h)  # positive definite: weight_rate > 0
    a_in = np.zeros((2 * m, m))  # u(k+i) <= u_max, then -u(k+i) <= -u_min, at the moves
    b_0 = np.empty(2 * m)
    b_u = np.empty((2 * m, 1))
    for i in range(m):
        for blk in range(i + 1):
            a_in[i, blk], a_in[m + i, blk] = 1.0, -1.0
        b_0[i], b_0[m + i] = ctl[_U_MAX], -ctl[_U_MIN]
        b_u[i, 0], b_u[m + i, 0] = -1.0, 1.0
    return Controller(
        ad,
        bd,
        bvd,
        j0,
        _matmul(gq, s_x),
        _matmul(gq, s_u),
        _matmul(gq, s_v),
        a_in,
        b_0,
        b_u,
        kalman_gain(ad, bd, bvd, ctl[_MD_NOISE]),
    )


# -- closed loop ----------------------------------------------------------------------------

_KERNEL_ROWS = ("e1", "e2", "steering", "curvature", "lateral_velocity", "yaw_rate")
_O_E1, _O_E2, _O_DELTA, _O_RHO, _O_VY, _O_R = range(len(_KERNEL_ROWS))


@njit(cache=True)
def _closed_loop(vx, e1_0, e2_0, rho, vehicle, p, m, ctl, dt, full_state, out):
    """One run into ``out`` ``(len(_KERNEL_ROWS), n)``; ``rho`` ``(n,)`` the road curvature.

    Per sample: measure ``e1, e2``; correct the estimate ``xc = [x; d]`` (or take the plant
    state); solve the QP (``mpc_step``'s update: hold the last move if the QP fails); advance
    the estimate (``mpc_predict``) and the plant with the move held over the sample.
    """
    n = rho.size
    c = controller(vx, vehicle, dt, p, m, ctl)
    preview = np.empty(n + p + 1)  # rho(k) .. rho(k+p), the last sample held
    for k in range(n + p + 1):
        preview[k] = rho[min(k, n - 1)]
    x, x_next = np.zeros(N_X), np.empty(N_X)
    x[X_E1], x[X_E2] = e1_0, e2_0
    xc, xc_next = np.zeros(N_STATE), np.empty(N_STATE)  # MATLAB's nominal initial state
    lb, ub = np.full(m, -np.inf), np.full(m, np.inf)
    f, b = np.empty(m), np.empty(2 * m)
    memory = np.zeros(m + 1, np.int64)
    max_iter = max(120, 4 * (2 * m + m))  # MATLAB's default cap
    delta = 0.0
    for k in range(n):
        if full_state:
            for i in range(N_X):
                xc[i] = x[i]
        else:
            innov_e1 = x[X_E1] - xc[X_E1]
            innov_e2 = x[X_E2] - xc[X_E2] - xc[N_X]
            for i in range(N_STATE):
                xc[i] += c.m_est[i, 0] * innov_e1 + c.m_est[i, 1] * innov_e2
        for i in range(m):
            s = c.f_u[i, 0] * delta
            for j in range(N_STATE):
                s += c.f_x[i, j] * xc[j]
            for j in range(p + 1):
                s += c.f_v[i, j] * preview[k + j]
            f[i] = s
        for i in range(2 * m):
            b[i] = c.b_0[i] + c.b_u[i, 0] * delta
        z, _, status, _ = solve_qp_factored(c.j0, f, lb, ub, c.a_in, b, memory, max_iter)
        if status == QP_OPTIMAL:
            delta += z[0]
        elif status == QP_INFEASIBLE:
            memory[0] = 0
        out[_O_E1, k], out[_O_E2, k] = x[X_E1], x[X_E2]
        out[_O_DELTA, k], out[_O_RHO, k] = delta, rho[k]
        out[_O_VY, k], out[_O_R, k] = x[X_VY], x[X_R]
        advance(c.ad, c.bd, c.bvd, x, delta, rho[k], x_next)
        advance(c.ad, c.bd, c.bvd, xc, delta, rho[k], xc_next)
        xc_next[N_X] = xc[N_X]
        x, x_next = x_next, x
        xc, xc_next = xc_next, xc


@njit(cache=True, parallel=True)
def _simulate_batch(vx, e1_0, e2_0, rho, vehicle, p, m, ctl, dt, full_state):
    """Kernel outputs ``(len(_KERNEL_ROWS), B, n)`` for ``B`` runs; ``rho`` ``(B, n)``."""
    batch, n = rho.shape
    out = np.empty((len(_KERNEL_ROWS), batch, n))
    for i in prange(batch):
        _closed_loop(vx[i], e1_0[i], e2_0[i], rho[i], vehicle, p, m, ctl, dt, full_state, out[:, i])
    return out


#: The DRL agents' steering saturation (rad): the Saturation block behind the RL Agent block.
DRL_STEERING_LIMIT = 0.5
#: Length of the DRL observation ``[int e1, e1, int e2, e2, e1', e2']``.
N_OBS = 6


@njit(cache=True)
def drl_observation(vx, x, integral_e1, integral_e2, rho, obs):
    """Write the card's observation ``[int e1 dt, e1, int e2 dt, e2, e1', e2']`` (m s, m,
    rad s, rad, m/s, rad/s; unnormalised) of the state ``x`` at curvature ``rho`` into ``obs``
    (6,); the integrals are the Forward-Euler ones, output before their update."""
    e1_rate, e2_rate = lane_rates(vx, x, rho)
    obs[0], obs[1] = integral_e1, x[X_E1]
    obs[2], obs[3] = integral_e2, x[X_E2]
    obs[4], obs[5] = e1_rate, e2_rate


@njit(cache=True)
def _closed_loop_drl(vx, e1_0, e2_0, rho, vehicle, dt, net, out):
    """One run under the agent ``net`` (an :class:`MLP`) into ``out`` ``(len(_KERNEL_ROWS),
    n)``: per sample, the observation (:func:`drl_observation`), the agent's steering
    saturated to :data:`DRL_STEERING_LIMIT`, the integrators' Forward-Euler update and the
    ZOH plant with the steering held over the sample (the agent's sample time is ``dt``)."""
    n = rho.size
    ad, bd, bvd = discretize(vx, vehicle, dt)
    work, obs, act = np.empty(2 * net.dims.max()), np.empty(N_OBS), np.empty(1)
    x, x_next = np.zeros(N_X), np.empty(N_X)
    x[X_E1], x[X_E2] = e1_0, e2_0
    integral_e1 = integral_e2 = 0.0
    for k in range(n):
        drl_observation(vx, x, integral_e1, integral_e2, rho[k], obs)
        mlp_act(net, obs, work, act)
        delta = min(max(act[0], -DRL_STEERING_LIMIT), DRL_STEERING_LIMIT)
        out[_O_E1, k], out[_O_E2, k] = x[X_E1], x[X_E2]
        out[_O_DELTA, k], out[_O_RHO, k] = delta, rho[k]
        out[_O_VY, k], out[_O_R, k] = x[X_VY], x[X_R]
        integral_e1 += dt * x[X_E1]
        integral_e2 += dt * x[X_E2]
        advance(ad, bd, bvd, x, delta, rho[k], x_next)
        x, x_next = x_next, x


@njit(cache=True, parallel=True)
def _simulate_batch_drl(vx, e1_0, e2_0, rho, vehicle, dt, net):
    """Kernel outputs ``(len(_KERNEL_ROWS), B, n)`` for ``B`` runs under the agent ``net``;
    ``rho`` ``(B, n)``."""
    batch, n = rho.shape
    out = np.empty((len(_KERNEL_ROWS), batch, n))
    for i in prange(batch):
        _closed_loop_drl(vx[i], e1_0[i], e2_0[i], rho[i], vehicle, dt, net, out[:, i])
    return out


OUTPUTS = (
    "lateral_deviation",
    "e1",
    "relative_yaw_angle",
    "e2",
    "lat_error",
    "yaw_error",
    "steering",
    "curvature",
    "lateral_velocity",
    "yaw_rate",
    "v",
)


class LaneKeeping(GridSystem):
    """The ``lka-t`` closed loop. Inputs (constants): ``Vx`` (m/s), ``e1_initial`` (m),
    ``e2_initial`` (rad); the value at t = 0 is used and a time-varying input is an error.

    Outputs (on the grid): ``lateral_deviation`` = ``e1`` (m), ``relative_yaw_angle`` = ``e2``
    (rad), ``lat_error`` = ``|e1|``, ``yaw_error`` = ``|e2|``, ``steering`` (MPC output
    ``delta``, rad, held over the sample), ``curvature`` (the road's ``rho`` the plant sees,
    1/m), ``lateral_velocity`` ``Vy`` (m/s), ``yaw_rate`` ``r`` (rad/s) and ``v`` (the
    longitudinal speed ``Vx``, m/s, read by S5).
    """

    def __init__(self, params: LKAParams) -> None:
        p = params
        signals = [
            InputSignal("Vx", p.vx_min, p.vx_max),
            InputSignal("e1_initial", p.e1_min, p.e1_max),
            InputSignal("e2_initial", p.e2_min, p.e2_max),
        ]
        super().__init__(signals, OUTPUTS, p.horizon, p.dt, name="lka-t")
        self.params = p
        self._vehicle = p.vehicle()
        self._ctl = p.controller()
        self._road = (
            None
            if p.curvature_speed is None
            else road_curvature(p.curvature_speed, self.times, p.dt)
        )

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        name = self.name
        if not np.all(np.isfinite(u)):
            raise InputError(f"{name}: Vx, e1_initial and e2_initial must be finite")
        if np.any(u != u[:, :1, :]):
            raise InputError(f"{name}: Vx, e1_initial and e2_initial are constants over the run")
        vx, e1_0, e2_0 = (np.ascontiguousarray(u[:, 0, i]) for i in range(3))
        if not np.all(vx > 0):
            raise InputError(f"{name}: Vx must be positive, got {vx.min()}")
        rho = self.road(vx)
        rows = dict(zip(_KERNEL_ROWS, self._kernel(vx, e1_0, e2_0, rho), strict=True))
        return {
            "lateral_deviation": rows["e1"],
            "relative_yaw_angle": rows["e2"],
            "lat_error": np.abs(rows["e1"]),
            "yaw_error": np.abs(rows["e2"]),
            "v": np.repeat(vx[:, None], self.times.size, axis=1),
            **rows,
        }

    def road(self, vx: F64) -> F64:
        """The curvature (1/m) each run ``(B,)`` of speeds ``vx`` (m/s) sees, ``(B, n)``: the
        ``curvature_speed`` profile, or each run's own when that is ``None``."""
        if self._road is None:
            return road_curvature(vx, self.times, self.params.dt)
        return np.tile(self._road, (vx.size, 1))

    def _kernel(self, vx: F64, e1_0: F64, e2_0: F64, rho: F64) -> F64:
        """The kernel rows ``(len(_KERNEL_ROWS), B, n)`` of the runs (the MPC loop)."""
        p = self.params
        return _simulate_batch(
            vx,
            e1_0,
            e2_0,
            rho,
            self._vehicle,
            p.prediction_horizon,
            p.control_horizon,
            self._ctl,
            p.dt,
            p.estimator == "full-state",
        )


class LaneKeepingDRL(LaneKeeping):
    """The LKA loop under a trained agent (``lka-ddpg``, ``lka-ppo``, ``lka-a2c``,
    ``lka-sac``): every ``dt`` the agent reads ``[int e1, e1, int e2, e2, e1', e2']`` and
    its action, saturated to ±:data:`DRL_STEERING_LIMIT`, is the steering; the plant, road,
    inputs and outputs are those of :class:`LaneKeeping` (``steering`` is the saturated
    action). The MPC fields of :class:`LKAParams` are not used."""

    def __init__(self, params: LKAParams, agent_id: str) -> None:
        super().__init__(params)
        self.name = agent_id
        self.agent, self.agent_info = load_agent(agent_id)

    def _kernel(self, vx: F64, e1_0: F64, e2_0: F64, rho: F64) -> F64:
        return _simulate_batch_drl(vx, e1_0, e2_0, rho, self._vehicle, self.params.dt, self.agent)


# -- registration ---------------------------------------------------------------------------


_INPUT_TEXT = (
    "inputs: the constants Vx in [10, 25] m/s, e1_initial in [-0.5, 0.5] m, e2_initial in "
    "[-0.1, 0.1] rad; road: double lane change at the 15 m/s profile. "
)
_SPECS_TEXT = (
    "S1: |e1| <= 0.85 on [0, 15]; S1-rq2 is the Breach string (the RQ2 table), S1-rq1 the "
    "RQ1 window."
)


def _benchmark(id: str, system: LaneKeeping, description: str) -> Benchmark:
    """An LKA entry: the RQ2 inputs and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, Constant()),
        spec_texts={
            "S1": "alw_[0,15] (abs(e1[t]) <= 0.85)",
            "S1-rq2": "alw_[0,15](abs(lateral_deviation[t]) < 0.85)",
            "S1-rq1": "alw_[0.9,15] (abs(e1[t]) <= 0.85)",
            "S2": "alw_[0,15] (abs(e2[t]) == 0 and abs(e1[t]) == 0)",
            "S3": "ev_[0,15] alw_[0,10] (abs(e1[t]) <= 0.5)",
            "S4": "phi3 := abs(e1[t]) <= 0.5; alw_[0,15] (not phi3 => ev_[0,1] phi3)",
            "S5": "ev_[0,15] (abs(v[t]) >= 1)",
        },
        description=description + _INPUT_TEXT + _SPECS_TEXT,
        params=system.params,
    )


def make_lka_t(**overrides: Any) -> Benchmark:
    """The ``lka-t`` entry; ``overrides`` replace fields of :class:`LKAParams`."""
    p = replace_params(LKAParams(), overrides, benchmark="lka-t")
    return _benchmark(
        "lka-t",
        LaneKeeping(p),
        "Lane keeping assist (MathWorks example) under an adaptive MPC on the front "
        "steering (|delta| <= 0.26 rad, horizon 10, built-in Kalman filter); ",
    )


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`LKAParams`, overridable)."""

    def build(p: LKAParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            LaneKeepingDRL(p, agent_id),
            f"Lane keeping assist (MathWorks example) under the {algo} agent (front steering "
            "in [-0.5, 0.5] rad every 0.1 s from [int e1, e1, int e2, e2, e1', e2']); ",
        )

    return params_factory(agent_id, LKAParams, build)


register("lka-t", make_lka_t)
register_trained({a: _drl_factory(a) for a in ("lka-ddpg", "lka-ppo", "lka-a2c", "lka-sac")})
