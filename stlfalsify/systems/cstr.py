"""``cstr-t``: MathWorks' exothermic CSTR under its nonlinear MPC with an EKF (CSTR).

Plant. A jacketed, perfectly mixed, constant-volume tank runs the first-order exothermic
reaction A -> B. States: reactor temperature ``T`` (K) and concentration ``CA`` (kgmol/m³);
inputs: feed concentration ``CA_i`` (kgmol/m³), feed temperature ``T_i`` (K) and coolant
temperature ``Tc`` (K, the controller output)::

    k(T)   = k0 exp(-(E/R) / T)                                          1/s
    dT/dt  = F/V (T_i - T) + UA/(rho Cp V) (Tc - T) + heat k(T) CA        heat = -dH/(rho Cp)
    dCA/dt = F/V (CA_i - CA) - k(T) CA

with ``F/V = 1``, ``UA/(rho Cp V) = 0.3`` 1/s, ``heat = 11.92`` K m³/kgmol,
``k0 = 34 930 800`` 1/s, ``E/R = 5963.6`` K; both integrators are limited below at 0.
``T(0) = 311.2639`` K, ``CA(0) = 8.5698`` kgmol/m³ is an equilibrium at ``Tc = 298.15``,
``CA_i = 10``, ``T_i = 298.15``. The feed concentration steps to 10.3 at 10 s.

Task. The reference ``r(t)`` ramps from 8.5698 down to 2 (slope -0.45 /s from 1 s, saturated
to [2, 10]), from low to high conversion, where the open-loop reactor is unstable. The input
``dist`` (kgmol/m³, in [0, 0.5]) is added to the measured concentration,
``RC = CA + dist``, and the requirements read ``error = |r - RC|``.

Controller: the benchmark's nonlinear MPC (``nlmpc``) with an extended Kalman filter, both
at ``dt = 0.1`` s, on the prediction model: the plant equations with the deliberate
mismatch ``k0 = 27 944 640``, ``E/R = 5894.14`` plus a constant output disturbance state
``Dist``, output ``y = CA + Dist``.

* **NMPC.** Horizon 6 steps, blocking ``[2 2 2]`` (three free values ``v_j`` of ``Tc``, each
  held two steps), hard rate bounds ``|Tc_k - Tc_{k-1}| <= 5`` K per step (on the three
  block moves), no ``Tc`` bounds, the toolbox's default weights with the MV scale factor 300::

      J = sum_{i=1..6} (r_k - y_{k+i})^2 + sum_j ((0.1 / 300) (v_j - v_{j-1}))^2,  v_0 = Tc_{k-1}

  ``r_k`` and the measured disturbances ``CA_i``, ``T_i`` are held over the horizon (no
  preview); ``Tc_{-1} = 298.15``. The prediction discretises the model with the implicit
  trapezoidal rule (the toolbox's rule for continuous models; ``Tc`` held over each step),
  each step solved by Newton's method.
* **Solver: a direct nonlinear solve of the 3-variable problem** (the card's recommended
  option; the toolbox runs fmincon's SQP to convergence): Gauss-Newton SQP on the block
  moves ``v_j - v_{j-1}`` (the rate bounds become a box) with exact sensitivities of the
  trapezoidal predictions, one box QP per iteration, a backtracking (Armijo) line search on
  the true cost, warm-started from the previous plan shifted by one step, until the step is
  below ``sqp_tol`` K (or ``sqp_max_iter`` iterations). The QP first checks the active set
  of the previous solve (KKT conditions on the reduced system: exact when it passes, the
  common case) and otherwise calls :func:`~stlfalsify.systems.controllers.qp.solve_qp`,
  warm-started from it. ``sqp_max_iter = 1`` gives one linearised (LTV) QP per step about
  the shifted plan (plus the line search).
* **EKF** (``UseCurrentEstimator`` on): at step ``k`` correct with ``RC_k`` (measurement
  ``CA + Dist``, noise 1e-3), output ``x(k|k)``, then predict with ``u_k = (CA_i, T_i, Tc_k)``.
  Its state transition keeps the benchmark's quirk: **10 forward-Euler substeps of 0.05 s,
  i.e. 0.5 s per 0.1-s call** (the MathWorks example's transition at Ts = 0.5, never
  updated). Process noise 1e-3 I, initial covariance 1e-3 I, initial state
  ``[311.2639, 8.5698, 0]``; Jacobians exact (MATLAB differentiates numerically).

DRL controllers (``cstr-ddpg``, ``cstr-ppo``, ``cstr-td3``, registered when their weights
ship, :mod:`stlfalsify.systems.agents`): the same plant and EKF (its MV input the DRL ``Tc``);
every ``dt`` the agent reads ``(T_hat, CA_hat, dist_hat, r, CA_i, T_i, r - RC)`` (card §6)
and commands ``Tc`` (K; DDPG/TD3 in [300, 500], PPO one of 300, 302, ..., 330), which the
"change rate regulator" clips to ``Tc_{k-1} +- regulator_rate`` (5 K, ``Tc_{-1} =
regulator_tc0`` = 300 K) before the plant. One control interval is :func:`measure` (``RC``,
EKF correction), :func:`observe`, the controller, :func:`regulate` (DRL only) and
:func:`advance` (EKF prediction, plant); the closed loops and the DRL environment
(:mod:`stlfalsify.rl.envs.cstr`) share these functions. The DRL entries have the inputs and
the requirements of ``cstr-t``.

Hybrids (``cstr-hs``, ``cstr-hr0.1``, ``cstr-hr1``, ``cstr-ha``, RQ3, card §7; registered
when ``cstr-td3`` ships): TD3 (through its regulator) and the NMPC act every step on the one
EKF; the applied ``Tc`` is TD3's when ``error >= 0.1`` (``hs``), when a held ``N(0, 1)`` draw
is positive (``hr``: 0.1 s or 1 s, the same sequence in every simulation as with the
artifact's seed 0), or the mean (``ha``). It drives the plant, the EKF and the NMPC's
``last_mv``, which starts at 0 (card §10.3: the NMPC's first move is within 5 K of 0).

Numerics and modelling choices (the reference card leaves these open):

* **Plant: RK4, ``substeps`` steps per 0.1-s interval** (default 1), with ``Tc``, ``CA_i``,
  ``T_i`` held over the interval (the feed step at 10 s falls on a grid point). Simulink's
  "FixedStepAuto" is unrecorded; RK4 at 0.1 s is converged (``substeps`` checks it). Both
  states are floored at 0 after every step (the integrators' lower limits).
* ``dist`` is sampled on the grid; it enters only the measurement and the outputs, so
  Simulink's interpolation between samples does not matter.
* The NMPC's solver tolerances are ours (fmincon's are not recorded in the artifact). The
  move weight (0.1 / 300)^2 ~ 1e-7 is negligible, so the controller is least-squares
  dead-beat tracking of ``y`` under the rate bounds, which are active in most steps.
* The MV scale factor 300 divides the rate weight (the toolbox's standard cost uses scaled
  variables), as the card reads it; ``mv_scale=1`` gives the unscaled reading.

Behaviour worth knowing. The closed loop settles on average on the card's equilibria, in a
small limit cycle (``Tc`` swings ~±4 K, ``error`` up to ~0.03 at ``dist = 0``), and is
sensitive: a 1e-9 K change of ``T(0)`` changes ``Tc`` by kelvins after ~16 s while the error
envelope stays alike, so single trajectories cannot be compared with Simulink's, only
statistics. During the ramp, disturbance steps (with the feed step at 10 s) often throw the
EKF far off (``dist_hat`` down to -6) and the error above 1 for a few seconds; by 25 s the
loop has recovered (largest error on [25, 30] over 1000 random inputs: 0.66).

Requirements (paper Table 2, card §8): ``S1`` ``|error| <= 0.5`` on [25, 30]; ``S1-rq2``
the Breach script verbatim (strict ``< 0.5``), the spec of the paper's RQ2 table;
``S1-rq1`` the RQ1 script's window (samples from t = 24.9 s); ``S2`` (``error == 0``) is a
metric (robustness = -max error); ``S3`` (◇_[25,30] □_[0,4], ``<= 0.4``) has its inner
window truncated at the 30-s horizon (the monitor's default). S4 and S5 are not defined.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from stlfalsify.signals import InputSignal, InputSpec, PiecewiseConstant
from stlfalsify.systems.agents import algorithm_name, load_agent, register_trained
from stlfalsify.systems.base import GridSystem
from stlfalsify.systems.controllers.hybrid import (
    HYBRID_VARIANTS,
    SwitchRule,
    blend,
    check_switch_seed,
    rule_description,
    simulation_seeds,
    switch_rule,
    switch_weight,
)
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


@dataclass(frozen=True)
class CSTRParams:
    """Parameters of ``cstr-t`` (K, kgmol/m³, s; rates per second unless stated)."""

    f_over_v: float = 1.0  # 1/s, F/V
    ua: float = 0.3  # 1/s, UA/(rho Cp V)
    heat: float = 11.92  # K m³/kgmol, -dH/(rho Cp)
    k0: float = 34930800.0  # 1/s, plant pre-exponential factor
    e_over_r: float = 5963.6  # K, plant activation temperature E/R
    k0_model: float = 27944640.0  # 1/s, k0 of the NMPC/EKF prediction model
    e_over_r_model: float = 5894.14  # K, E/R of the prediction model
    t0: float = 311.2639  # K, initial reactor temperature
    ca0: float = 8.5698  # kgmol/m³, initial concentration (and initial reference)
    tc0: float = 298.15  # K, NMPC last_mv at t = 0
    ca_feed: float = 10.0  # kgmol/m³, feed concentration before the step
    ca_feed_final: float = 10.3  # kgmol/m³, after the step
    ca_feed_step_time: float = 10.0  # s
    t_feed: float = 298.15  # K, feed temperature
    ramp_start: float = 1.0  # s, the reference ramp starts
    ramp_slope: float = -0.45  # kgmol/(m³ s)
    r_min: float = 2.0  # kgmol/m³, reference saturation
    r_max: float = 10.0  # kgmol/m³
    mpc_horizon: int = 6  # prediction horizon, steps of dt
    block: int = 2  # steps per move block (horizon / block free moves)
    rate_max: float = 5.0  # K per step, |Tc_k - Tc_{k-1}| bound
    output_weight: float = 1.0  # OV weight (OV scale factor 1)
    rate_weight: float = 0.1  # MV-rate weight
    mv_scale: float = 300.0  # K, MV scale factor (the rate weight is divided by it)
    sqp_max_iter: int = 20  # Gauss-Newton SQP iterations per control step
    sqp_tol: float = 1e-6  # K, SQP stops when the largest move change is below this
    ekf_substeps: int = 10  # forward-Euler substeps per EKF transition
    ekf_substep: float = 0.05  # s, their length (10 x 0.05 = 0.5 s per 0.1-s call)
    process_noise: float = 1e-3  # EKF process noise variance (each state)
    measurement_noise: float = 1e-3  # EKF measurement noise variance, (kgmol/m³)²
    p0: float = 1e-3  # EKF initial covariance (each state)
    regulator_tc0: float = 300.0  # K, DRL change-rate regulator's previous output at t = 0
    regulator_rate: float = 5.0  # K per step, DRL change-rate regulator bound
    dist_min: float = 0.0  # kgmol/m³, disturbance range (falsification)
    dist_max: float = 0.5  # kgmol/m³
    horizon: float = 30.0  # s
    dt: float = 0.1  # s, controller, EKF and output sample period
    substeps: int = 1  # plant RK4 steps per grid interval

    def __post_init__(self) -> None:
        for f in fields(self):
            if not np.isfinite(getattr(self, f.name)):
                raise ValueError(f"cstr-t: {f.name} must be finite, got {getattr(self, f.name)}")
        positive = ("k0", "e_over_r", "k0_model", "e_over_r_model", "t0", "mv_scale", "sqp_tol")
        for name in (*positive, "ekf_substep", "measurement_noise"):
            if not getattr(self, name) > 0:
                raise ValueError(f"cstr-t: {name} must be positive, got {getattr(self, name)}")
        for name in ("ua", "f_over_v", "ca0", "rate_max", "process_noise", "p0", "regulator_rate"):
            if getattr(self, name) < 0:
                raise ValueError(f"cstr-t: {name} must be >= 0, got {getattr(self, name)}")
        if not (self.output_weight > 0 and self.rate_weight > 0):
            raise ValueError("cstr-t: output_weight and rate_weight must be positive")
        for name in ("mpc_horizon", "block", "sqp_max_iter", "ekf_substeps", "substeps"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"cstr-t: {name} must be a positive int, got {value!r}")
        if self.mpc_horizon % self.block:
            raise ValueError("cstr-t: mpc_horizon must be a multiple of block")
        if not (self.r_min <= self.r_max and self.dist_min <= self.dist_max):
            raise ValueError("cstr-t: need r_min <= r_max and dist_min <= dist_max")

    def plant(self) -> F64:
        """The plant's ``[F/V, UA/(rho Cp V), heat, k0, E/R]`` (layout :data:`_MODEL_FIELDS`)."""
        return np.array([self.f_over_v, self.ua, self.heat, self.k0, self.e_over_r])

    def model(self) -> F64:
        """The prediction model's ``[F/V, UA/(rho Cp V), heat, k0, E/R]``."""
        return np.array([self.f_over_v, self.ua, self.heat, self.k0_model, self.e_over_r_model])

    def reference(self, times: F64) -> F64:
        """``r(t)`` (kgmol/m³) on ``times`` (s): ``ca0`` ramping from ``ramp_start``, saturated."""
        ramp = self.ca0 + self.ramp_slope * np.maximum(times - self.ramp_start, 0.0)
        return np.clip(ramp, self.r_min, self.r_max)

    def feed(self, times: F64) -> F64:
        """``CA_i(t)`` (kgmol/m³) on ``times`` (s)."""
        after = times >= self.ca_feed_step_time - 1e-9 * self.horizon
        return np.where(after, self.ca_feed_final, self.ca_feed)

    def controller(self) -> F64:
        """Controller settings as a float64 array, laid out as :data:`_CTRL_FIELDS`.

        The move weight is relative to the output weight (the minimiser depends on the
        ratio only): ``(rate_weight / mv_scale / output_weight)^2``.
        """
        move = self.rate_weight / self.mv_scale / self.output_weight
        values = {
            "dt": self.dt,
            "rate_max": self.rate_max,
            "move_weight2": move * move,
            "sqp_tol": self.sqp_tol,
            "sqp_max_iter": self.sqp_max_iter,
            "mpc_horizon": self.mpc_horizon,
            "block": self.block,
            "ekf_substep": self.ekf_substep,
            "ekf_substeps": self.ekf_substeps,
            "process_noise": self.process_noise,
            "measurement_noise": self.measurement_noise,
        }
        return np.array([float(values[name]) for name in _CTRL_FIELDS])


@dataclass(frozen=True)
class CSTRHybridParams(CSTRParams):
    """Parameters of the hybrids (``cstr-hs``, ``cstr-hr0.1``, ``cstr-hr1``, ``cstr-ha``; card
    §7): those of :class:`CSTRParams` with the NMPC's ``last_mv`` starting at ``tc0 = 0`` (the
    hybrid models' Unit Delay has no initial condition), and the switch: ``switch_threshold``
    (kgmol/m³, ``switch_error``: TD3 acts when ``error >= switch_threshold``), ``switch_seed``
    and ``switch_per_simulation`` (the random rule's seed, the same switching sequence in every
    simulation unless ``switch_per_simulation``;
    :func:`~stlfalsify.systems.controllers.hybrid.simulation_seeds`)."""

    tc0: float = 0.0  # K, the NMPC's last_mv at t = 0 (hybrid models: Unit Delay IC 0)
    switch_threshold: float = 0.1  # kgmol/m³, switch_error of the scenario rule
    switch_seed: int = 0  # the Random Number block's seed
    switch_per_simulation: bool = False  # the artifact's seed is fixed (card §7, §10.4)

    def __post_init__(self) -> None:
        check_switch_seed(self.switch_seed, "cstr hybrid")
        super().__post_init__()


#: The agent of every CSTR hybrid (card §7: TD3).
HYBRID_AGENT = "cstr-td3"

# Layout of the model arrays (plant and prediction model) and of the controller array.
_MODEL_FIELDS = ("f_over_v", "ua", "heat", "k0", "e_over_r")
_FV, _UA, _HEAT, _K0, _ER = range(len(_MODEL_FIELDS))
_CTRL_FIELDS = (
    "dt",
    "rate_max",
    "move_weight2",
    "sqp_tol",
    "sqp_max_iter",
    "mpc_horizon",
    "block",
    "ekf_substep",
    "ekf_substeps",
    "process_noise",
    "measurement_noise",
)
_DT, _RATE, _MOVE2, _TOL, _SQP_IT, _HOR, _BLK, _EKF_H, _EKF_N, _QN, _RN = range(len(_CTRL_FIELDS))

# -- plant and prediction model ---------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _reactor(t, ca, ca_i, t_i, tc, m):
    """The reactor with parameters ``m`` (:data:`_MODEL_FIELDS`) at ``T = t`` (K),
    ``CA = ca``: ``(dT/dt, dCA/dt, j00, j01, j10, j11)`` in K/s and kgmol/(m³ s), with the
    state Jacobian ``j = d(dT/dt, dCA/dt)/d(T, CA)`` row-major. ``Tc`` enters linearly:
    ``d(dT/dt)/dTc = m[_UA]``, ``d(dCA/dt)/dTc = 0``.
    """
    k = m[_K0] * np.exp(-m[_ER] / t)
    dk = k * m[_ER] / (t * t) * ca  # d(k CA)/dT
    d_t = m[_FV] * (t_i - t) + m[_UA] * (tc - t) + m[_HEAT] * k * ca
    d_ca = m[_FV] * (ca_i - ca) - k * ca
    return d_t, d_ca, -m[_FV] - m[_UA] + m[_HEAT] * dk, m[_HEAT] * k, -dk, -m[_FV] - k


@njit(cache=True, error_model="numpy")
def _rk4(t, ca, ca_i, t_i, tc, h, m):
    """One RK4 step of length ``h`` (s), inputs held; both states floored at 0."""
    a1, b1, _, _, _, _ = _reactor(t, ca, ca_i, t_i, tc, m)
    a2, b2, _, _, _, _ = _reactor(t + 0.5 * h * a1, ca + 0.5 * h * b1, ca_i, t_i, tc, m)
    a3, b3, _, _, _, _ = _reactor(t + 0.5 * h * a2, ca + 0.5 * h * b2, ca_i, t_i, tc, m)
    a4, b4, _, _, _, _ = _reactor(t + h * a3, ca + h * b3, ca_i, t_i, tc, m)
    t_new = t + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    ca_new = ca + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return max(t_new, 0.0), max(ca_new, 0.0)


@njit(cache=True, error_model="numpy")
def _trapezoid(x0, x1, f0, f1, j00, j01, j10, j11, ca_i, t_i, tc, h, m):
    """Implicit trapezoidal step ``z = x + h/2 (f(x) + f(z))`` of length ``h``, ``Tc`` held,
    from ``x`` with ``f(x) = (f0, f1)`` and state Jacobian ``j`` there.

    Newton's method from the linearly implicit guess ``z = x + (I - h/2 j)^-1 h f(x)``.
    Returns ``(z0, z1, f0, f1, j00, j01, j10, j11)`` at the new state.
    """
    half = 0.5 * h
    m00, m01, m10, m11 = 1.0 - half * j00, -half * j01, -half * j10, 1.0 - half * j11
    det = m00 * m11 - m01 * m10
    z0 = x0 + h * (m11 * f0 - m01 * f1) / det
    z1 = x1 + h * (m00 * f1 - m10 * f0) / det
    for _ in range(20):
        g0, g1, k00, k01, k10, k11 = _reactor(z0, z1, ca_i, t_i, tc, m)
        r0 = z0 - x0 - half * (f0 + g0)
        r1 = z1 - x1 - half * (f1 + g1)
        if abs(r0) <= 1e-10 * (1.0 + abs(z0)) and abs(r1) <= 1e-10 * (1.0 + abs(z1)):
            break
        m00, m01, m10, m11 = 1.0 - half * k00, -half * k01, -half * k10, 1.0 - half * k11
        det = m00 * m11 - m01 * m10
        z0 -= (m11 * r0 - m01 * r1) / det
        z1 -= (m00 * r1 - m10 * r0) / det
    return z0, z1, g0, g1, k00, k01, k10, k11


# -- NMPC ---------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _predict(xh, r, ca_i, t_i, u_prev, moves, m, ctrl, y, g, sens):
    """The NMPC cost of the block ``moves`` (nm,) (K, applied from ``u_prev``, the last MV):
    ``sum_i (y(k+i) - r)^2 + move_weight2 sum_j moves_j^2``.

    Writes the predicted outputs ``y(k+1) .. y(k+p)`` into ``y`` (p,) and ``dy/dmoves``
    into ``g`` (p, nm). ``xh = (T, CA, Dist)`` is the EKF estimate ``x(k|k)``; ``sens`` is
    (2, nm) scratch for ``d(T, CA)/dmoves``. Implicit trapezoidal steps of ``dt``, ``Dist``
    constant.
    """
    h, blk, nm = ctrl[_DT], int(ctrl[_BLK]), moves.size
    ua = m[_UA]
    x0, x1 = xh[0], xh[1]
    f0, f1, j00, j01, j10, j11 = _reactor(x0, x1, ca_i, t_i, u_prev, m)
    sens[:, :] = 0.0
    tc = u_prev
    cost = 0.0
    for j in range(nm):
        cost += ctrl[_MOVE2] * moves[j] ** 2
    for i in range(y.size):
        blk_i = i // blk
        if i % blk == 0:  # Tc enters linearly: only dT/dt changes, by ua * move
            tc += moves[blk_i]
            f0 += ua * moves[blk_i]
        z0, z1, f0, f1, k00, k01, k10, k11 = _trapezoid(
            x0, x1, f0, f1, j00, j01, j10, j11, ca_i, t_i, tc, h, m
        )
        # (I - h/2 J(z)) dz = (I + h/2 J(x)) dx + h b dTc,  b = (ua, 0)
        half = 0.5 * h
        a00, a01, a10, a11 = 1.0 - half * k00, -half * k01, -half * k10, 1.0 - half * k11
        det = a00 * a11 - a01 * a10
        for c in range(nm):
            s0, s1 = sens[0, c], sens[1, c]
            q0 = s0 + half * (j00 * s0 + j01 * s1) + (h * ua if c <= blk_i else 0.0)
            q1 = s1 + half * (j10 * s0 + j11 * s1)
            sens[0, c] = (a11 * q0 - a01 * q1) / det
            sens[1, c] = (a00 * q1 - a10 * q0) / det
            g[i, c] = sens[1, c]
        x0, x1 = z0, z1
        j00, j01, j10, j11 = k00, k01, k10, k11
        y[i] = x1 + xh[2]
        cost += (y[i] - r) ** 2
    return cost


@njit(cache=True, error_model="numpy")
def _solve_on_active_set(hess, grad, lb, ub, side, step):
    """Try an active set of the box QP ``min 0.5 s' H s + grad' s``, ``lb <= s <= ub``.

    ``side[i]`` is -1 (``s_i = lb_i``), +1 (``s_i = ub_i``) or 0 (free). Writes the minimiser
    with those bounds as equalities into ``step`` and returns True when it satisfies the
    KKT conditions (free variables inside the box, multipliers of the fixed bounds >= 0),
    i.e. ``step`` is the QP's unique solution (``H`` positive definite).
    """
    n = grad.size
    free = np.empty(n, np.int64)
    nf = 0
    for i in range(n):
        if side[i] == 0:
            free[nf] = i
            nf += 1
        else:
            step[i] = lb[i] if side[i] < 0 else ub[i]
    chol = np.empty((nf, nf))  # Cholesky factor of H[free, free]; rhs -> solution
    rhs = np.empty(nf)
    for a in range(nf):
        s = -grad[free[a]]
        for i in range(n):
            if side[i] != 0:
                s -= hess[free[a], i] * step[i]
        rhs[a] = s
        for b in range(a + 1):
            v = hess[free[a], free[b]]
            for c in range(b):
                v -= chol[a, c] * chol[b, c]
            if a == b:
                if not v > 0.0:
                    return False
                chol[a, a] = np.sqrt(v)
            else:
                chol[a, b] = v / chol[b, b]
    for a in range(nf):  # forward, then back substitution
        for c in range(a):
            rhs[a] -= chol[a, c] * rhs[c]
        rhs[a] /= chol[a, a]
    for a in range(nf - 1, -1, -1):
        for c in range(a + 1, nf):
            rhs[a] -= chol[c, a] * rhs[c]
        rhs[a] /= chol[a, a]
        i = free[a]
        step[i] = rhs[a]
        if not lb[i] - 1e-9 * (1.0 + abs(lb[i])) <= step[i] <= ub[i] + 1e-9 * (1.0 + abs(ub[i])):
            return False
    for i in range(n):
        if side[i] != 0:
            mult = grad[i]  # (H s + grad)_i, the multiplier of a lower bound
            for j in range(n):
                mult += hess[i, j] * step[j]
            if side[i] * mult > 1e-10 * (1.0 + abs(grad[i])):
                return False
    return True


@njit(cache=True, error_model="numpy")
def _box_qp(hess, grad, lb, ub, active):
    """``(step, ok)``: the minimiser of ``0.5 s' H s + grad' s`` over ``lb <= s <= ub``.

    ``active`` is :func:`~stlfalsify.systems.controllers.qp.solve_qp`'s warm-start memory
    (ids ``i``: ``s_i >= lb_i``, ``n + i``: ``s_i <= ub_i``). Its active set is tried first
    (:func:`_solve_on_active_set`, exact when it passes, the common case along a trajectory);
    otherwise ``solve_qp`` solves the QP from that warm start and updates ``active``.
    """
    n = grad.size
    side = np.zeros(n, np.int64)
    for w in range(min(active[0], n)):
        k = active[1 + w]
        if 0 <= k < 2 * n:
            side[k % n] = -1 if k < n else 1
    step = np.empty(n)
    if _solve_on_active_set(hess, grad, lb, ub, side, step):
        return step, True
    no_rows, no_rhs = np.zeros((0, n)), np.zeros(0)
    cap = max(120, 4 * (2 * n + n))  # MATLAB's default: max(120, 4 (constraints + variables))
    step, _, status, _ = solve_qp(hess, grad, lb, ub, no_rows, no_rhs, active, cap)
    return step, status == QP_OPTIMAL


@njit(cache=True, error_model="numpy")
def _nmpc(xh, r, ca_i, t_i, u_prev, moves, active, m, ctrl, work, g, g_try, sens):
    """One NMPC solve; returns the coolant command ``Tc`` (K). ``moves`` (nm,) holds the warm
    start on entry and the optimal block moves (K) on return, ``active`` (nm + 1,) the QP
    warm-start memory.

    Gauss-Newton SQP on the moves in ``[-rate_max, rate_max]``: per iteration one box QP
    (:func:`_box_qp`) on the linearised predictions, then a backtracking (Armijo) line
    search on the true cost; stops when the step is below ``sqp_tol``. ``work`` is
    (5, max(p, nm)) scratch; ``g``, ``g_try`` (p, nm).
    """
    p, nm = g.shape
    rate, move2 = ctrl[_RATE], ctrl[_MOVE2]
    y, y_try, trial, lb, ub = work[0, :p], work[1, :p], work[2, :nm], work[3, :nm], work[4, :nm]
    hess = np.empty((nm, nm))
    grad = np.empty(nm)
    cost = _predict(xh, r, ca_i, t_i, u_prev, moves, m, ctrl, y, g, sens)
    for _ in range(int(ctrl[_SQP_IT])):
        for a in range(nm):
            s = 0.0
            for i in range(p):
                s += g[i, a] * (y[i] - r)
            grad[a] = 2.0 * (s + move2 * moves[a])
            for b in range(nm):
                s = 0.0
                for i in range(p):
                    s += g[i, a] * g[i, b]
                hess[a, b] = 2.0 * (s + (move2 if a == b else 0.0))
            lb[a], ub[a] = -rate - moves[a], rate - moves[a]
        step, ok = _box_qp(hess, grad, lb, ub, active)
        slope = 0.0
        size = 0.0
        for a in range(nm):
            slope += grad[a] * step[a]
            size = max(size, abs(step[a]))
        if not ok or not slope < 0.0:
            break
        if size <= ctrl[_TOL]:  # converged: take the last (tiny) step without a line search
            for a in range(nm):
                moves[a] = min(max(moves[a] + step[a], -rate), rate)
            break
        alpha = 1.0
        for _ in range(30):
            for a in range(nm):
                trial[a] = moves[a] + alpha * step[a]
            cost_try = _predict(xh, r, ca_i, t_i, u_prev, trial, m, ctrl, y_try, g_try, sens)
            if cost_try <= cost + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
        else:
            break
        for a in range(nm):
            moves[a] = trial[a]
        y, y_try = y_try, y  # the trial's predictions are the next linearisation
        g, g_try = g_try, g
        cost = cost_try
        if alpha * size <= ctrl[_TOL]:
            break
    return u_prev + moves[0]


# -- EKF ----------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _ekf_correct(xh, cov, y, noise):
    """Correct ``xh`` (3,), ``cov`` (3, 3) in place with the measurement ``y = x1 + x2``."""
    ph = np.empty(3)  # P H'
    for i in range(3):
        ph[i] = cov[i, 1] + cov[i, 2]
    s = ph[1] + ph[2] + noise
    innovation = y - xh[1] - xh[2]
    for i in range(3):
        xh[i] += ph[i] / s * innovation
    for i in range(3):
        for j in range(3):
            cov[i, j] -= ph[i] * ph[j] / s


@njit(cache=True, error_model="numpy")
def _ekf_predict(xh, cov, ca_i, t_i, tc, m, ctrl):
    """Predict ``xh``, ``cov`` in place: ``ekf_substeps`` forward-Euler substeps of
    ``ekf_substep`` s of the prediction model (``Dist`` constant), ``P = F P F' + Q``."""
    h = ctrl[_EKF_H]
    f00, f01, f10, f11 = 1.0, 0.0, 0.0, 1.0  # d x_end / d x_start (T, CA block)
    x0, x1 = xh[0], xh[1]
    for _ in range(int(ctrl[_EKF_N])):
        d0, d1, j00, j01, j10, j11 = _reactor(x0, x1, ca_i, t_i, tc, m)
        e00, e01, e10, e11 = 1.0 + h * j00, h * j01, h * j10, 1.0 + h * j11
        f00, f01, f10, f11 = (
            e00 * f00 + e01 * f10,
            e00 * f01 + e01 * f11,
            e10 * f00 + e11 * f10,
            e10 * f01 + e11 * f11,
        )
        x0, x1 = x0 + h * d0, x1 + h * d1
    xh[0], xh[1] = x0, x1
    # P <- F P F' + Q with F = blockdiag([[f00, f01], [f10, f11]], 1)
    for j in range(3):
        a, b = cov[0, j], cov[1, j]
        cov[0, j], cov[1, j] = f00 * a + f01 * b, f10 * a + f11 * b
    for i in range(3):
        a, b = cov[i, 0], cov[i, 1]
        cov[i, 0], cov[i, 1] = f00 * a + f01 * b, f10 * a + f11 * b
        cov[i, i] += ctrl[_QN]


# -- one control interval, shared by the closed loops and the DRL environment --------------------


@njit(cache=True, error_model="numpy")
def measure(ca, dist, xh, cov, ctrl):
    """The measured concentration ``RC = CA + dist`` (kgmol/m³), returned, and the EKF's
    correction with it (``xh`` (3,), ``cov`` (3, 3) in place: ``x(k|k)``).

    The closed loops (:func:`_simulate_batch`, :func:`_simulate_batch_drl`) and the DRL
    environment (:mod:`stlfalsify.rl.envs.cstr`) share it and :func:`advance`.
    """
    rc = ca + dist
    _ekf_correct(xh, cov, rc, ctrl[_RN])
    return rc


@njit(cache=True, error_model="numpy")
def advance(t, ca, xh, cov, ca_i, t_i, tc, plant, model, ctrl, substeps):
    """The loop over one interval ``dt`` with the coolant temperature ``tc`` (K) applied:
    the EKF prediction with ``u = (ca_i, t_i, tc)`` (``xh``, ``cov`` in place) and the plant
    from ``(T, CA) = (t, ca)`` (K, kgmol/m³), ``substeps`` RK4 steps with the inputs held.
    Returns the plant's new ``(T, CA)``."""
    _ekf_predict(xh, cov, ca_i, t_i, tc, model, ctrl)
    h = ctrl[_DT] / substeps
    for _ in range(substeps):
        t, ca = _rk4(t, ca, ca_i, t_i, tc, h, plant)
    return t, ca


@njit(cache=True, error_model="numpy")
def observe(xh, r, ca_i, t_i, rc, obs):
    """The DRL agents' observation (card §6) into ``obs`` (7,): the EKF estimate
    ``(T_hat, CA_hat, dist_hat)`` (K, kgmol/m³, kgmol/m³), the reference ``r``, the feed
    concentration ``ca_i``, the feed temperature ``t_i`` (K) and the signed ``r - rc``."""
    obs[0], obs[1], obs[2] = xh[0], xh[1], xh[2]
    obs[3], obs[4], obs[5] = r, ca_i, t_i
    obs[6] = r - rc


@njit(cache=True, error_model="numpy")
def regulate(action, tc_prev, rate):
    """The DRL "change rate regulator": the agent's ``action`` (K) clipped to
    ``tc_prev +- rate`` (``tc_prev``: the regulator's own previous output, K)."""
    return min(max(action, tc_prev - rate), tc_prev + rate)


# -- closed loop --------------------------------------------------------------------------------

OUTPUTS = ("error", "RC", "CA", "T", "r", "Tc", "CA_i", "T_hat", "CA_hat", "dist_hat")
#: Outputs of the hybrids: :data:`OUTPUTS` (``Tc`` the applied command) and ``controller``,
#: TD3's weight in it (1: TD3 acted, 0: the NMPC, 0.5: the average).
HYBRID_OUTPUTS = (*OUTPUTS, "controller")


@njit(cache=True, error_model="numpy")
def _record(out, b, k, rc, r, ca, t, tc, ca_i, xh):
    """Write the :data:`OUTPUTS` of batch row ``b`` at grid step ``k`` into ``out``."""
    out[0, b, k] = abs(r - rc)
    out[1, b, k] = rc
    out[2, b, k] = ca
    out[3, b, k] = t
    out[4, b, k] = r
    out[5, b, k] = tc
    out[6, b, k] = ca_i
    out[7, b, k] = xh[0]
    out[8, b, k] = xh[1]
    out[9, b, k] = xh[2]


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch(dist, r, ca_feed, t_feed, x0, tc0, p0, plant, model, ctrl, substeps):
    """Outputs ``(len(OUTPUTS), B, n)`` for disturbances ``dist`` ``(B, n)`` on the grid."""
    batch, n = dist.shape
    out = np.empty((len(OUTPUTS), batch, n))
    p = int(ctrl[_HOR])
    nm = p // int(ctrl[_BLK])
    for b in prange(batch):
        t, ca = x0[0], x0[1]
        xh = np.array([x0[0], x0[1], 0.0])  # EKF estimate (T, CA, Dist)
        cov = p0 * np.eye(3)
        moves = np.zeros(nm)  # NMPC plan (block moves, K), the next warm start
        active = np.zeros(nm + 1, np.int64)
        work = np.empty((5, max(p, nm)))
        g, g_try, sens = np.empty((p, nm)), np.empty((p, nm)), np.empty((2, nm))
        u_prev = tc0
        for k in range(n):
            rc = measure(ca, dist[b, k], xh, cov, ctrl)
            args = (moves, active, model, ctrl, work, g, g_try, sens)
            tc = _nmpc(xh, r[k], ca_feed[k], t_feed, u_prev, *args)
            _record(out, b, k, rc, r[k], ca, t, tc, ca_feed[k], xh)
            if k == n - 1:
                break
            t, ca = advance(t, ca, xh, cov, ca_feed[k], t_feed, tc, plant, model, ctrl, substeps)
            u_prev = tc
            for j in range(nm - 1):  # warm start: the plan shifted by one step
                moves[j] = moves[j + 1]
            moves[nm - 1] = 0.0
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch_drl(
    dist, r, ca_feed, t_feed, x0, p0, plant, model, ctrl, substeps, net, tc0, rate
):
    """Outputs ``(len(OUTPUTS), B, n)`` for disturbances ``dist`` ``(B, n)`` under the agent
    ``net`` (an :class:`MLP`) acting every grid step (the agents' sample time is ``dt``) on
    the card's observation (:func:`observe`), through the change-rate regulator
    (:func:`regulate`, previous output ``tc0`` at t = 0, bound ``rate`` K per step)."""
    batch, n = dist.shape
    out = np.empty((len(OUTPUTS), batch, n))
    for b in prange(batch):
        t, ca = x0[0], x0[1]
        xh = np.array([x0[0], x0[1], 0.0])
        cov = p0 * np.eye(3)
        work = np.empty(2 * net.dims.max())
        obs = np.empty(7)
        act = np.empty(net.low.size)
        tc = tc0
        for k in range(n):
            rc = measure(ca, dist[b, k], xh, cov, ctrl)
            observe(xh, r[k], ca_feed[k], t_feed, rc, obs)
            mlp_act(net, obs, work, act)
            tc = regulate(act[0], tc, rate)
            _record(out, b, k, rc, r[k], ca, t, tc, ca_feed[k], xh)
            if k == n - 1:
                break
            t, ca = advance(t, ca, xh, cov, ca_feed[k], t_feed, tc, plant, model, ctrl, substeps)
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch_hybrid(
    dist, r, ca_feed, t_feed, x0, tc0, p0, plant, model, ctrl, substeps, net, tc0_rl, rate,
    rule: SwitchRule, seeds,
):  # fmt: skip
    """Outputs ``(len(HYBRID_OUTPUTS), B, n)`` for disturbances ``dist`` ``(B, n)`` under a
    hybrid of the agent ``net`` (controller A, through its change-rate regulator) and the
    NMPC (B), both acting every step on the one EKF (card §7).

    The agent branch is :func:`_simulate_batch_drl`'s, its regulator tracking its *own*
    output (``tc0_rl`` at t = 0, bound ``rate``); the NMPC is :func:`_simulate_batch`'s with
    ``last_mv`` the *applied* ``Tc`` of the previous step (``tc0`` at t = 0). The applied
    ``Tc`` (:func:`~stlfalsify.systems.controllers.hybrid.blend` with TD3's weight
    :func:`~stlfalsify.systems.controllers.hybrid.switch_weight` under ``rule``, the
    scenario rule reading ``error = |r - RC|``; ``seeds`` (B,) the switch seeds) drives the
    plant, the EKF prediction and the NMPC's ``last_mv``.
    """
    batch, n = dist.shape
    out = np.empty((len(HYBRID_OUTPUTS), batch, n))
    p = int(ctrl[_HOR])
    nm = p // int(ctrl[_BLK])
    for b in prange(batch):
        t, ca = x0[0], x0[1]
        xh = np.array([x0[0], x0[1], 0.0])
        cov = p0 * np.eye(3)
        moves = np.zeros(nm)
        active = np.zeros(nm + 1, np.int64)
        work = np.empty((5, max(p, nm)))
        g, g_try, sens = np.empty((p, nm)), np.empty((p, nm)), np.empty((2, nm))
        work_net = np.empty(2 * net.dims.max())
        obs = np.empty(7)
        act = np.empty(net.low.size)
        u_prev = tc0
        tc_rl = tc0_rl
        for k in range(n):
            rc = measure(ca, dist[b, k], xh, cov, ctrl)
            args = (moves, active, model, ctrl, work, g, g_try, sens)
            tc_mpc = _nmpc(xh, r[k], ca_feed[k], t_feed, u_prev, *args)
            observe(xh, r[k], ca_feed[k], t_feed, rc, obs)
            mlp_act(net, obs, work_net, act)
            tc_rl = regulate(act[0], tc_rl, rate)
            w = switch_weight(rule, seeds[b], k, abs(r[k] - rc))
            tc = blend(w, tc_rl, tc_mpc)
            _record(out, b, k, rc, r[k], ca, t, tc, ca_feed[k], xh)
            out[len(OUTPUTS), b, k] = w
            if k == n - 1:
                break
            t, ca = advance(t, ca, xh, cov, ca_feed[k], t_feed, tc, plant, model, ctrl, substeps)
            u_prev = tc
            for j in range(nm - 1):
                moves[j] = moves[j + 1]
            moves[nm - 1] = 0.0
    return out


class CSTR(GridSystem):
    """The ``cstr-t`` closed loop. Input ``dist`` (kgmol/m³); outputs (on the grid):

    ``error`` (``|r - RC|``, kgmol/m³), ``RC`` (measured concentration ``CA + dist``), ``CA``
    (kgmol/m³) and ``T`` (K) of the reactor, ``r`` (reference), ``Tc`` (coolant temperature
    command, K, held over the step), ``CA_i`` (feed concentration) and the EKF estimates
    ``T_hat``, ``CA_hat``, ``dist_hat`` (``x(k|k)``, the last the output-disturbance state).
    """

    def __init__(
        self, params: CSTRParams, outputs: tuple[str, ...] = OUTPUTS, name: str = "cstr-t"
    ) -> None:
        p = params
        super().__init__(
            [InputSignal("dist", p.dist_min, p.dist_max)], outputs, p.horizon, p.dt, name=name
        )
        self.params = p
        self._r = p.reference(self.times)
        self._ca_feed = p.feed(self.times)
        self._plant, self._model, self._ctrl = p.plant(), p.model(), p.controller()
        self._x0 = np.array([p.t0, p.ca0])

    def _simulate(self, u: F64) -> dict[str, F64]:
        p = self.params
        out = _simulate_batch(
            np.ascontiguousarray(u[:, :, 0]),
            self._r,
            self._ca_feed,
            p.t_feed,
            self._x0,
            p.tc0,
            p.p0,
            self._plant,
            self._model,
            self._ctrl,
            p.substeps,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class CSTRDRL(CSTR):
    """The CSTR loop under a trained agent (``cstr-ddpg``, ``cstr-ppo``, ``cstr-td3``): the
    EKF of ``cstr-t`` (its MV input the regulated DRL ``Tc``), the agent every ``dt`` on
    :func:`observe`'s observation, its action (K) through the change-rate regulator
    (``regulator_tc0``, ``regulator_rate``) to the plant; outputs those of :class:`CSTR`."""

    def __init__(self, params: CSTRParams, agent_id: str) -> None:
        super().__init__(params)
        self.name = agent_id
        self.agent, self.agent_info = load_agent(agent_id)

    def _simulate(self, u: F64) -> dict[str, F64]:
        p = self.params
        out = _simulate_batch_drl(
            np.ascontiguousarray(u[:, :, 0]),
            self._r,
            self._ca_feed,
            p.t_feed,
            self._x0,
            p.p0,
            self._plant,
            self._model,
            self._ctrl,
            p.substeps,
            self.agent,
            p.regulator_tc0,
            p.regulator_rate,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class CSTRHybrid(CSTR):
    """The CSTR loop under a hybrid (card §7) of the TD3 agent ``cstr-td3`` (through its
    change-rate regulator) and the NMPC of :class:`CSTR`, both acting every ``dt`` on the
    one EKF; ``variant`` (a key of
    :data:`~stlfalsify.systems.controllers.hybrid.HYBRID_VARIANTS`) picks the applied ``Tc``:

    * ``hs``: TD3 when ``error >= switch_threshold`` (0.1), else the NMPC;
    * ``hr0.1`` / ``hr1``: TD3 when an ``N(0, 1)`` draw held for 0.1 s / 1 s is positive;
    * ``ha``: the mean of the two commands.

    The NMPC's ``last_mv`` is the applied ``Tc`` (``tc0`` = 0 at t = 0). Outputs
    :data:`HYBRID_OUTPUTS`.
    """

    def __init__(self, params: CSTRHybridParams, variant: str) -> None:
        super().__init__(params, HYBRID_OUTPUTS, f"cstr-{variant}")
        self.variant = variant
        self.rule = switch_rule(variant, params.dt, params.switch_threshold, inclusive=True)
        self.agent, self.agent_info = load_agent(HYBRID_AGENT)

    def _simulate(self, u: F64) -> dict[str, F64]:
        p = self.params
        out = _simulate_batch_hybrid(
            np.ascontiguousarray(u[:, :, 0]),
            self._r,
            self._ca_feed,
            p.t_feed,
            self._x0,
            p.tc0,
            p.p0,
            self._plant,
            self._model,
            self._ctrl,
            p.substeps,
            self.agent,
            p.regulator_tc0,
            p.regulator_rate,
            self.rule,
            simulation_seeds(u, p.switch_seed, p.switch_per_simulation),
        )
        return dict(zip(HYBRID_OUTPUTS, out, strict=True))


# -- registration -------------------------------------------------------------------------------


_INPUT_TEXT = (
    "moving the reactor to high conversion (CA 8.57 -> 2); input: disturbance dist in "
    "[0, 0.5] kgmol/m³ added to the measured concentration, 6 pieces of 5 s. "
)
_SPECS_TEXT = (
    "S1: |r - (CA + dist)| <= 0.5 on [25, 30]; S1-rq2 is the Breach script's strict < 0.5 "
    "(the RQ2 table), S1-rq1 the RQ1 script's window from 24.9 s."
)


def _benchmark(id: str, system: CSTR, description: str) -> Benchmark:
    """A CSTR entry: the RQ2 inputs and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(6)),
        spec_texts={
            "S1": "alw_[25,30] (abs(error[t]) <= 0.5)",
            "S1-rq2": "alw_[25,30](abs(error[t]) < 0.5)",
            "S1-rq1": "alw_[24.9,30] (abs(error[t]) <= 0.5)",
            "S2": "alw_[25,30] (abs(error[t]) == 0)",
            "S3": "ev_[25,30] alw_[0,4] (abs(error[t]) <= 0.4)",
        },
        description=description + _INPUT_TEXT + _SPECS_TEXT,
        params=system.params,
    )


def make_cstr_t(**overrides: Any) -> Benchmark:
    """The ``cstr-t`` entry; ``overrides`` replace fields of :class:`CSTRParams`."""
    p = replace_params(CSTRParams(), overrides, benchmark="cstr-t")
    return _benchmark(
        "cstr-t",
        CSTR(p),
        "Exothermic CSTR (MathWorks nlmpc example) under a nonlinear MPC with an EKF, ",
    )


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`CSTRParams`, overridable)."""

    def build(p: CSTRParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            CSTRDRL(p, agent_id),
            f"Exothermic CSTR (MathWorks nlmpc example) under the {algo} agent (coolant "
            "temperature Tc every 0.1 s from the EKF estimate, r, CA_i, T_i and r - RC, "
            "rate-limited to 5 K per step), ",
        )

    return params_factory(agent_id, CSTRParams, build)


def _hybrid_factory(variant: str) -> BenchmarkFactory:
    """The factory of the hybrid ``cstr-<variant>`` (:class:`CSTRHybridParams`, overridable)."""
    id = f"cstr-{variant}"

    def build(p: CSTRHybridParams) -> Benchmark:
        rule = rule_description(
            variant,
            f"TD3 when error >= {p.switch_threshold:g}, else the NMPC",
            "the mean of TD3's and the NMPC's Tc",
            "TD3 or the NMPC",
        )
        return _benchmark(
            id,
            CSTRHybrid(p, variant),
            f"Exothermic CSTR (MathWorks nlmpc example) under a hybrid of its NMPC + EKF and "
            f"the TD3 agent ({rule}), ",
        )

    return params_factory(id, CSTRHybridParams, build)


register("cstr-t", make_cstr_t)
register_trained({a: _drl_factory(a) for a in ("cstr-ddpg", "cstr-ppo", "cstr-td3")})
register_trained({f"cstr-{v}": _hybrid_factory(v) for v in HYBRID_VARIANTS}, needs=[HYBRID_AGENT])
