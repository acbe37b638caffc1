"""``wt-t``: the simplified NREL 5 MW wind turbine (ARCH-COMP WT) under its traditional loop.

Plant. A one-DOF rotor/drive train, a one-DOF fore-aft tower and a second-order pitch
actuator. States ``Omega`` (rotor speed, rad/s), ``xT``, ``xT_dot`` (tower-top displacement,
m, and velocity, m/s), ``theta_a``, ``theta_a_dot`` (actuated blade pitch, rad, rad/s)::

    v = v0 - xT_dot,   lambda = R Omega / v
    Ma = 1/2 rho pi R^3 cP(lambda, theta_a) v^2 / lambda        aerodynamic torque, N m
    Fa = 1/2 rho pi R^2 cT(lambda, theta_a) v^2                 thrust, N
    J dOmega/dt = Ma - Mg / r_gb                                r_gb = 1/97
    m_Te ddxT = Fa - k_Te (xT - xT0) - c_Te xT_dot
    ddtheta_a = w_p^2 (theta_c - theta_a) - 2 xi w_p dtheta_a

``cP`` and ``cT`` are the model's fitted full cubic polynomials in ``(lambda, theta_a [rad])``
(``aeromaps3.mat``, 10 coefficients each, :data:`CP_COEFFS`, :data:`CT_COEFFS`). ``J`` is the
drive-train inertia *as coded* in the parameter file, ``J_H + 3 J_B + J_G r_gb^2`` (physically
``J_G / r_gb^2``; the coded value is kept). The tower spring rests at ``xT0``, the initial
displacement.

Controller (traditional). First-order filters (0.25 Hz) on the generator speed
``Omega / r_gb`` and on the pitch ``theta_a``; a gain-scheduled collective-pitch PI with
anti-windup on ``e = omega_g_filtered - omega_g_rated``::

    GS = 1 / (1 + theta_a^- / 0.1099965)        theta_a^- : actual pitch of the previous step
    u  = GS (Kp e + I),   theta_d = sat_[0, pi/2](u),   dI/dt = (Kp e - AW (u - theta_d)) / TI

then a rate limiter +-8 deg/s (initial output 0) giving the command ``theta_c``. The DISCON
variable-speed torque law (regions 1, 1.5, 2, 2.5, 3, on the filtered generator speed and
``theta_c``), a rate limiter +-15 000 N m/s (initial output 0: the torque ramps up from 0 at
t = 0) and an upper saturation 47 402.91 N m give ``Mg``.

Input. Hub-height wind speed ``vin`` (m/s) in [8, 16]: Breach ``UniStep`` with 9 control
points, i.e. 9 pieces of 70 s over [0, 630], sampled at ``dt = 0.1`` s. Any other wind series
can be driven through :meth:`WindTurbine.simulate_wind` (interpolated onto the grid) or by
passing the samples on the grid to ``simulate``; ``make("wt-t", dt=0.01)`` gives the grid of
the artifact's reference run.

Numerics and modelling choices (where the reference card leaves things open):

* **RK4** (the traditional models' ode4) with ``substeps`` steps per grid interval (default
  1, i.e. 0.1 s as in the RQ2 script; the reference run used 0.01 s). The filters and the PI
  integrator are states of the RK4 right-hand side; the discrete elements are updated once
  per RK4 step and held over it: the ``Memory`` on the actual pitch (gain schedule), both rate
  limiters (rate x step, initial output 0 at t = 0) and the torque saturation. The torque law
  reads the rate-limited pitch command of the same step.
* **Wind inside a step** is interpolated linearly between the grid samples
  (``interpolate_wind=True``, Simulink's default for a root Inport fed with samples: a step
  of the piecewise-constant input is then a ramp over one grid interval, as in the model fed
  by Breach); ``False`` holds the sample of the step start.
* **Initial conditions** from the parameter file: they follow the first sample of the
  turbulent wind file ``ClassA_12_19_1`` (``v00 = 9.607561`` m/s), not the test input:
  ``theta_a = 0``, ``Omega0 = 1.2173828`` rad/s, filtered speed ``Omega0 / r_gb``,
  ``xT0 = v00^2 (1/2 rho pi R^2) / k_Te``, integrator ``I = 0``. The mismatch with a test
  input starting anywhere in [8, 16] gives a start-up transient before 30 s (the specs skip
  it).
* **Guards** (not in the model; never active under the traditional loop for winds in
  [8, 16], where ``lambda`` stays above 4): ``v`` is floored at 0.1 m/s before ``lambda =
  R Omega / v``, ``lambda`` at :data:`LAMBDA_MIN` = 3 (the lower end of the fitted maps'
  validity), and ``Omega`` at 0 after every RK4 step (no reverse rotation). They keep a
  torque agent that stalls the rotor, or a pathological input, finite and physical: below
  lambda ~ 2 the fitted ``cP`` and ``cT`` turn negative, ``cP / lambda`` diverges as the
  rotor stops and a negative ``cT`` undamps the tower. A stalled rotor stays at ``Omega =
  0`` while the generator torque exceeds the aerodynamic one at ``lambda = 3``.
* **DRL loops** ``wt-ddpg``, ``wt-ppo`` (:class:`WindTurbineDRL`, registered when their
  weights ship; parameters :func:`drl_params`): the torque law is replaced by the agent, which
  every ``agent_ts`` = 0.1 s reads :func:`observe`'s observation ``[omega_g_f, theta^-,
  omega_g_f - omega_g_rated, theta^- - theta_d^-]`` (rad/s and deg, unit delays at the
  agent's sample, IC 0) and outputs the torque in kN m (:data:`DRL_TORQUE_RANGE` / 1000,
  times :data:`DRL_ACTION_GAIN`; an agent trained on a normalised box is mapped onto that
  range, :func:`action_map`), which drives the same rate limiter and saturation.
  ``pitch_cap`` = :data:`DRL_PITCH_CAP` = 0.24 rad is the RL models' extra saturation of the
  pitch command after the anti-windup loop (the integrator can still wind above it). The RL
  models' solver ode1be is not modelled (RK4 for both). The same plant step
  (:func:`advance`) runs the traditional loop, the DRL loop and the DRL environment
  :mod:`stlfalsify.rl.envs.wt`. The output ``region`` of a DRL loop is the region the DISCON
  law would be in (the RL models have no such outport; ``WT4`` reads it).

Requirements. The paper's Table 2 on ``theta`` (filtered pitch, deg): ``S1``
``alw_[30,630] theta <= 14.2`` (the requirement of RQ2: ``S1-rq2`` is the Breach string
``phi1`` verbatim on ``Out6``), ``S2`` ``theta == 0`` (a metric: the RQ1 script reads it as
the mean/max of ``|theta - theta_d|``), ``S3`` ``ev_[30,630] alw_[0,500] theta <= 14`` (the
inner window is truncated at the 630 s horizon, the monitor's default), ``S4``
``alw_[30,630] (theta > 14 -> ev_[0,5] theta <= 14)``. ``WT1`` ... ``WT4`` are the Breach
strings ``phi1`` ... ``phi4`` verbatim on the model's outport names ``Out1`` ... ``Out6``
(outputs of this system as aliases): as the card notes, ``phi2`` reads ``Out4`` (filtered
generator speed, rpm) and ``phi4`` reads ``Out1`` (the torque-law region), a naming mismatch
of the artifact kept as is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from stlfalsify.signals import InputSignal, InputSpec, PiecewiseConstant
from stlfalsify.systems.agents import load_agent, register_trained
from stlfalsify.systems.base import GridSystem
from stlfalsify.systems.controllers.mlp import mlp_act
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)
from stlfalsify.trace import Trace

#: Extra saturation of the pitch command in the RL models, rad (13.75 deg).
DRL_PITCH_CAP = 0.24
#: Torque range of the RL agent's action, N m (``rlNumericSpec`` [21, 47.40291] kN m).
DRL_TORQUE_RANGE = (21000.0, 47402.91)
#: The RL models' gain from the agent's action (kN m) to the torque demand (N m).
DRL_ACTION_GAIN = 1000.0

#: Lower end of the aero maps' validity (card §4); lambda is floored there (a guard).
LAMBDA_MIN = 3.0
#: Terms ``(p, q)`` of ``lambda^p theta^q`` of the fitted aero maps (``polyvaln`` order).
AERO_TERMS = ((3, 0), (2, 1), (2, 0), (1, 2), (1, 1), (1, 0), (0, 3), (0, 2), (0, 1), (0, 0))
#: Power coefficient ``cP(lambda, theta [rad])``, coefficients of :data:`AERO_TERMS`.
CP_COEFFS = np.array(
    [
        -4.6455068127e-04,
        -7.4780487295e-02,
        -2.4581758591e-03,
        -3.7274053567e-01,
        7.1114752591e-02,
        1.7593246383e-01,
        3.8980878533e00,
        -3.5143634574e00,
        1.5993902967e00,
        -4.0412901212e-01,
    ]
)
#: Thrust coefficient ``cT(lambda, theta [rad])``, coefficients of :data:`AERO_TERMS`.
CT_COEFFS = np.array(
    [
        1.6822335898e-03,
        -5.1511804960e-03,
        -4.7219724810e-02,
        1.1647582568e00,
        -1.5257616486e00,
        5.5320691852e-01,
        6.9142783525e00,
        -1.0967542963e01,
        6.0006362782e00,
        -9.8017278862e-01,
    ]
)


@dataclass(frozen=True)
class WTParams:
    """Parameters of ``wt-t`` (SI units: m, kg, s, rad, N, N m; speeds of the torque law in
    rad/s of the generator)."""

    rho: float = 1.225  # kg/m^3, air density
    radius: float = 63.0  # m, rotor radius
    gear_ratio: float = 1.0 / 97.0  # r_gb, generator speed = Omega / r_gb
    j_hub: float = 115926.0  # kg m^2
    j_blade: float = 11776047.0  # kg m^2, per blade (3 blades)
    j_gen: float = 534.116  # kg m^2, generator
    tower_mass: float = 0.25 * 522617.0 + 240000.0 + 56780.0 + 3 * 17740.0  # kg, modal mass
    tower_freq: float = 0.31994  # Hz, first fore-aft mode
    tower_damping: float = 0.01  # damping ratio zeta
    pitch_omega: float = 2.0 * math.pi  # rad/s, actuator natural frequency
    pitch_xi: float = 0.7  # actuator damping ratio
    filter_tf: float = 1.0 / (0.25 * 2.0 * math.pi)  # s, measurement filter time constant
    omega_g_rated: float = 122.9096  # rad/s, generator speed set-point (1173.7 rpm)
    kp: float = 0.01882681  # s, pitch PI gain (rad per rad/s)
    ki: float = 0.008068634  # 1/s * s, integral gain (TI = kp / ki = 2.333 s)
    gs_theta: float = 0.1099965  # rad, gain schedule GS = 1 / (1 + theta / gs_theta)
    anti_windup: float = 1.0  # AW gain of the back-calculation
    pitch_min: float = 0.0  # rad, PI output saturation
    pitch_max: float = math.pi / 2  # rad
    pitch_rate: float = 8.0 * math.pi / 180.0  # rad/s, rate limiter of the pitch command
    pitch_cap: float = math.inf  # rad, extra command cap of the RL models (DRL_PITCH_CAP)
    # DISCON torque law (generator side)
    vs_rgn3_speed: float = 121.6805  # rad/s, region-3 entry speed (VS_RtGnSp)
    vs_rgn3_pitch: float = 0.01745329  # rad, region 3 when theta_c >= 1 deg
    vs_rated_power: float = 5296610.0  # W, region 3: Mg = P / omega_g
    vs_cutin_speed: float = 70.16224  # rad/s, region 1 below
    vs_rgn2_start: float = 91.21091  # rad/s, region 1.5 below
    vs_rgn2_end: float = 119.01377  # rad/s, region 2.5 from here
    vs_rgn2_k: float = 2.332287  # N m s^2, region 2: Mg = k omega_g^2
    vs_slope15: float = 921.8302  # N m s, region 1.5 slope
    vs_slope25: float = 3935.036  # N m s, region 2.5 slope
    vs_sync_speed: float = 110.61864  # rad/s, region 2.5 zero (121.6805 / 1.1)
    torque_rate: float = 15000.0  # N m/s, torque rate limiter
    torque_max: float = 47402.91  # N m, torque saturation (no lower limit)
    torque_controller: str = "discon"  # "discon" (wt-t); "agent" = the RL torque agent
    agent_ts: float = 0.1  # s, sample time of the torque agent (a multiple of dt; "agent")
    # initial conditions (parameter file: from the first sample of ClassA_12_19_1)
    v00: float = 9.607561  # m/s, wind the ICs are computed for
    omega0: float = 1.2173828  # rad/s, rotor speed (11.625 rpm)
    theta0: float = 0.0  # rad, pitch (actuator, filter and memory)
    # input and grid
    v_min: float = 8.0  # m/s, wind range (falsification)
    v_max: float = 16.0  # m/s
    n_cp: int = 9  # control points of the piecewise-constant wind (70 s each)
    horizon: float = 630.0  # s
    dt: float = 0.1  # s, grid and output sample period
    substeps: int = 1  # RK4 steps per grid interval
    interpolate_wind: bool = True  # linear wind between grid samples (else zero-order hold)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("pitch_cap", "torque_controller"):
                continue
            if not np.isfinite(value):
                raise ValueError(f"wt-t: {f.name} must be finite, got {value}")
        positive = (
            "rho", "radius", "gear_ratio", "tower_mass", "tower_freq", "pitch_omega",
            "filter_tf", "kp", "ki", "gs_theta", "pitch_rate", "torque_rate", "omega0",
        )  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"wt-t: {name} must be positive, got {getattr(self, name)}")
        if not (self.pitch_min < self.pitch_max and self.v_min <= self.v_max):
            raise ValueError("wt-t: need pitch_min < pitch_max and v_min <= v_max")
        if not self.pitch_cap > self.pitch_min:  # also rejects NaN
            raise ValueError(f"wt-t: pitch_cap must exceed pitch_min, got {self.pitch_cap}")
        if self.torque_controller == "agent":
            ratio = self.agent_ts / self.dt
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ValueError(f"wt: agent_ts must be a multiple of dt, got {self.agent_ts}")
        elif self.torque_controller != "discon":
            raise ValueError(
                f"wt-t: torque_controller must be 'discon' or 'agent', got "
                f"{self.torque_controller!r}"
            )
        for name in ("substeps", "n_cp"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"wt-t: {name} must be a positive int, got {value!r}")

    @property
    def inertia(self) -> float:
        """Drive-train inertia as coded, ``J_H + 3 J_B + J_G r_gb^2`` (kg m^2)."""
        return self.j_hub + 3.0 * self.j_blade + self.j_gen * self.gear_ratio**2

    @property
    def tower_stiffness(self) -> float:
        """``k_Te = m_Te (2 pi f0)^2`` (N/m)."""
        return self.tower_mass * (2.0 * math.pi * self.tower_freq) ** 2

    @property
    def tower_damper(self) -> float:
        """``c_Te = 4 pi m_Te zeta f0`` (kg/s)."""
        return 4.0 * math.pi * self.tower_mass * self.tower_damping * self.tower_freq

    @property
    def x_t0(self) -> float:
        """Initial (and spring rest) tower displacement ``v00^2 (rho pi R^2 / 2) / k_Te`` (m)."""
        return self.v00**2 * 0.5 * self.rho * math.pi * self.radius**2 / self.tower_stiffness


# -- model ---------------------------------------------------------------------------------

# State layout and parameter array layout.
X_OM, X_XT, X_VT, X_TH, X_DTH, X_WGF, X_THF, X_I = range(8)
N_STATES = 8
# Discrete memory: Memory on the actual pitch, the two rate limiters' outputs, started flag.
M_THETA, M_THC, M_MG, M_STARTED = range(4)
N_MEM = 4
_C_FIELDS = (
    "radius", "gear_ratio", "pitch_omega", "pitch_xi", "filter_tf", "omega_g_rated", "kp",
    "ki", "gs_theta", "anti_windup", "pitch_min", "pitch_max", "pitch_rate", "pitch_cap",
    "vs_rgn3_speed", "vs_rgn3_pitch", "vs_rated_power", "vs_cutin_speed", "vs_rgn2_start",
    "vs_rgn2_end", "vs_rgn2_k", "vs_slope15", "vs_slope25", "vs_sync_speed", "torque_rate",
    "torque_max",
)  # fmt: skip
(
    _R, _RGB, _WP, _XI, _TF, _WRATED, _KP, _KI, _GS, _AW, _PMIN, _PMAX, _PRATE, _PCAP,
    _R3W, _R3P, _PRATED, _CUTIN, _R2START, _R2END, _K2, _S15, _S25, _SYNC, _TRATE, _TMAX,
    _MA, _FA, _J, _M, _K, _C, _XT0,
) = range(len(_C_FIELDS) + 7)  # fmt: skip

#: Outputs on the grid (``Out1`` ... ``Out6`` are the model's outport names, aliases).
OUTPUTS = (
    "theta", "Omega", "omega_g", "Mg", "region", "theta_d", "theta_a", "xT", "v_rel",
    "Out1", "Out2", "Out3", "Out4", "Out5", "Out6",
)  # fmt: skip
_N_BASE = 9  # outputs computed by the kernel; the aliases are views of them
_ALIASES = {"Out1": "region", "Out2": "Mg", "Out3": "theta_d", "Out4": "omega_g",
            "Out5": "Omega", "Out6": "theta"}  # fmt: skip
_RPM = 30.0 / math.pi
_DEG = 180.0 / math.pi


def _param_array(p: WTParams) -> NDArray[np.float64]:
    c = [getattr(p, name) for name in _C_FIELDS]
    c += [
        0.5 * p.rho * math.pi * p.radius**3,
        0.5 * p.rho * math.pi * p.radius**2,
        p.inertia,
        p.tower_mass,
        p.tower_stiffness,
        p.tower_damper,
        p.x_t0,
    ]
    return np.array(c, dtype=np.float64)


@njit(cache=True, error_model="numpy")
def _aero(lam, th, a):
    """``sum a_i lambda^p_i theta^q_i`` over :data:`AERO_TERMS` (``polyvaln``)."""
    l2 = lam * lam
    t2 = th * th
    return (
        a[0] * l2 * lam + a[1] * l2 * th + a[2] * l2 + a[3] * lam * t2 + a[4] * lam * th
        + a[5] * lam + a[6] * t2 * th + a[7] * t2 + a[8] * th + a[9]
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _torque_law(wg, theta_c, c):
    """DISCON: ``(torque N m, region)`` at filtered generator speed ``wg`` (rad/s)."""
    if wg >= c[_R3W] or theta_c >= c[_R3P]:
        return c[_PRATED] / wg, 3.0
    if wg <= c[_CUTIN]:
        return 0.0, 1.0
    if wg < c[_R2START]:
        return c[_S15] * (wg - c[_CUTIN]), 1.5
    if wg < c[_R2END]:
        return c[_K2] * wg * wg, 2.0
    return c[_S25] * (wg - c[_SYNC]), 2.5


@njit(cache=True, error_model="numpy")
def _pi_output(x, gs, c):
    """``(u, theta_d)``: the PI output and its [pitch_min, pitch_max] saturation, rad."""
    u = gs * (c[_KP] * (x[X_WGF] - c[_WRATED]) + x[X_I])
    return u, min(max(u, c[_PMIN]), c[_PMAX])


@njit(cache=True, error_model="numpy")
def _rhs(x, v0, theta_c, mg, gs, c, cp, ct, dx):
    """Closed-loop derivatives into ``dx``; returns the relative wind ``v`` (m/s)."""
    v = max(v0 - x[X_VT], 0.1)
    lam = max(c[_R] * x[X_OM] / v, LAMBDA_MIN)
    th = x[X_TH]
    m_aero = c[_MA] * _aero(lam, th, cp) * v * v / lam
    f_aero = c[_FA] * _aero(lam, th, ct) * v * v
    dx[X_OM] = (m_aero - mg / c[_RGB]) / c[_J]
    dx[X_XT] = x[X_VT]
    dx[X_VT] = (f_aero - c[_K] * (x[X_XT] - c[_XT0]) - c[_C] * x[X_VT]) / c[_M]
    dx[X_TH] = x[X_DTH]
    dx[X_DTH] = c[_WP] * c[_WP] * (theta_c - th) - 2.0 * c[_XI] * c[_WP] * x[X_DTH]
    dx[X_WGF] = (x[X_OM] / c[_RGB] - x[X_WGF]) / c[_TF]
    dx[X_THF] = (th - x[X_THF]) / c[_TF]
    u, theta_d = _pi_output(x, gs, c)
    dx[X_I] = (c[_KP] * (x[X_WGF] - c[_WRATED]) - c[_AW] * (u - theta_d)) * c[_KI] / c[_KP]
    return v


def initial_state(p: WTParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(x0, mem0)``: the continuous states (layout ``X_*``) and the discrete memory (layout
    ``M_*``: actual pitch of the ``Memory`` block, rad; pitch command and torque after their
    rate limiters, rad and N m, both IC 0; a started flag) at t = 0 (parameter-file ICs)."""
    x0 = np.zeros(N_STATES)
    x0[X_OM] = p.omega0
    x0[X_XT] = p.x_t0
    x0[X_TH] = x0[X_THF] = p.theta0
    x0[X_WGF] = p.omega0 / p.gear_ratio
    x0[X_I] = p.theta0 * (1.0 + p.theta0 / p.gs_theta)
    mem0 = np.zeros(N_MEM)
    mem0[M_THETA] = p.theta0
    return x0, mem0


@njit(cache=True, error_model="numpy", inline="always")
def advance(x, mem, v0, v1, demand, law, c, cp, ct, dt, substeps, k1, k2, k3, k4, xs):
    """One grid interval ``dt`` (s) of the turbine and its pitch loop, ``x`` and ``mem`` in
    place; returns the outputs at the interval's start (the :data:`OUTPUTS` up to ``v_rel``,
    in their units; ``region`` is the DISCON law's region of the state, also under an agent).

    ``x`` (``N_STATES``,) and ``mem`` (``N_MEM``,) as from :func:`initial_state`; ``v0``,
    ``v1``: wind speeds (m/s) at the interval's ends (linear in between; equal for a hold);
    ``law`` True: the DISCON torque law drives the torque rate limiter, else ``demand`` (N m,
    the agent's torque, held); ``c``, ``cp``, ``ct``: :func:`_param_array` and the aero maps;
    ``substeps`` RK4 steps, each with the discrete elements updated once and held (the rate
    limiters output their IC 0 at t = 0); ``k1`` ... ``k4``, ``xs``: (``N_STATES``,) scratch.
    The closed loops and the DRL environment (:mod:`stlfalsify.rl.envs.wt`) share it (inlined
    into the kernels: a call per grid step would cost half the loop's time).
    """
    h = dt / substeps
    theta_mem, theta_c, m_rl, started = mem[M_THETA], mem[M_THC], mem[M_MG], mem[M_STARTED]
    theta_out = omega_out = wg_out = mg_out = region_out = thc_out = tha_out = xt_out = 0.0
    v_out = 0.0
    for s in range(substeps):
        gs = 1.0 / (1.0 + theta_mem / c[_GS])
        _, theta_d = _pi_output(x, gs, c)
        theta_d = min(theta_d, c[_PCAP])
        if started == 0.0:  # rate limiters output their IC at t = 0
            started = 1.0
            m_raw, region = _torque_law(x[X_WGF], theta_c, c)
        else:
            step = c[_PRATE] * h
            theta_c += min(max(theta_d - theta_c, -step), step)
            m_raw, region = _torque_law(x[X_WGF], theta_c, c)
            if not law:
                m_raw = demand
            step = c[_TRATE] * h
            m_rl += min(max(m_raw - m_rl, -step), step)
        mg = min(m_rl, c[_TMAX])
        a = s / substeps
        va = v0 + a * (v1 - v0)
        vm = v0 + (a + 0.5 / substeps) * (v1 - v0)
        ve = v0 + (a + 1.0 / substeps) * (v1 - v0)
        v_rel = _rhs(x, va, theta_c, mg, gs, c, cp, ct, k1)
        if s == 0:
            theta_out, omega_out, wg_out = x[X_THF] * _DEG, x[X_OM] * _RPM, x[X_WGF] * _RPM
            mg_out, region_out, thc_out = mg, region, theta_c * _DEG
            tha_out, xt_out, v_out = x[X_TH] * _DEG, x[X_XT], v_rel
        theta_mem = x[X_TH]
        for i in range(N_STATES):
            xs[i] = x[i] + 0.5 * h * k1[i]
        _rhs(xs, vm, theta_c, mg, gs, c, cp, ct, k2)
        for i in range(N_STATES):
            xs[i] = x[i] + 0.5 * h * k2[i]
        _rhs(xs, vm, theta_c, mg, gs, c, cp, ct, k3)
        for i in range(N_STATES):
            xs[i] = x[i] + h * k3[i]
        _rhs(xs, ve, theta_c, mg, gs, c, cp, ct, k4)
        for i in range(N_STATES):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        x[X_OM] = max(x[X_OM], 0.0)  # no reverse rotation (a guard, see the module docstring)
    mem[M_THETA], mem[M_THC], mem[M_MG], mem[M_STARTED] = theta_mem, theta_c, m_rl, started
    return (theta_out, omega_out, wg_out, mg_out, region_out, thc_out, tha_out, xt_out, v_out)


@njit(cache=True, inline="always")
def _record(out, b, k, rec):
    """``out[:, b, k] = rec`` (the outputs of :func:`advance`)."""
    out[0, b, k], out[1, b, k], out[2, b, k] = rec[0], rec[1], rec[2]
    out[3, b, k], out[4, b, k], out[5, b, k] = rec[3], rec[4], rec[5]
    out[6, b, k], out[7, b, k], out[8, b, k] = rec[6], rec[7], rec[8]


def action_map(low: float, high: float) -> tuple[float, float]:
    """``(offset, gain)`` (N m, N m per action unit): the torque demand ``offset + gain * a``
    of an agent whose action box is ``[low, high]``. The card's box ``[21, 47.40291]`` (kN m,
    to float32 rounding) is the RL models' gain x1000 (:data:`DRL_ACTION_GAIN`, offset 0);
    any other box (a normalised ``[-1, 1]``) maps affinely onto :data:`DRL_TORQUE_RANGE`."""
    lo, hi = DRL_TORQUE_RANGE
    if math.isclose(low * DRL_ACTION_GAIN, lo, rel_tol=1e-6) and math.isclose(
        high * DRL_ACTION_GAIN, hi, rel_tol=1e-6
    ):
        return 0.0, DRL_ACTION_GAIN
    if not high > low:
        raise ValueError(f"wt: the agent's action box [{low}, {high}] is empty")
    gain = (hi - lo) / (high - low)
    return lo - gain * low, gain


@njit(cache=True, inline="always")
def observe(x, theta_prev, theta_d_prev, c, obs):
    """The DRL torque agent's observation (card §6) into ``obs`` (4,): ``[omega_g_f, theta^-,
    omega_g_f - omega_g_rated, theta^- - theta_d^-]`` with the filtered generator speed
    ``omega_g_f`` (rad/s) and the unit-delayed filtered pitch ``theta^-`` and rate-limited
    pitch command ``theta_d^-`` (deg, the values of the previous agent sample)."""
    obs[0] = x[X_WGF]
    obs[1] = theta_prev
    obs[2] = x[X_WGF] - c[_WRATED]
    obs[3] = theta_prev - theta_d_prev


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch(wind, x0, mem0, c, cp, ct, dt, substeps, interpolate):
    """Outputs ``(_N_BASE, B, n)`` for wind speeds ``wind`` ``(B, n)`` (m/s) on the grid."""
    batch, n = wind.shape
    out = np.empty((_N_BASE, batch, n))
    for b in prange(batch):
        x = x0.copy()
        mem = mem0.copy()
        stages = np.empty((5, N_STATES))
        k1, k2, k3, k4, xs = stages[0], stages[1], stages[2], stages[3], stages[4]
        for k in range(n):
            w0 = wind[b, k]
            w1 = wind[b, k + 1] if (interpolate and k + 1 < n) else w0
            rec = advance(x, mem, w0, w1, 0.0, True, c, cp, ct, dt, substeps, k1, k2, k3, k4, xs)
            _record(out, b, k, rec)
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch_drl(
    wind, x0, mem0, c, cp, ct, dt, substeps, interpolate, net, every, offset, gain
):
    """Outputs ``(_N_BASE, B, n)`` under the torque agent ``net`` (an :class:`MLP`) acting
    every ``every`` grid steps on :func:`observe`'s observation; ``offset + gain * action``
    (N m, :func:`action_map`) is the torque demand, held until the next sample."""
    batch, n = wind.shape
    out = np.empty((_N_BASE, batch, n))
    for b in prange(batch):
        x = x0.copy()
        mem = mem0.copy()
        stages = np.empty((5, N_STATES))
        k1, k2, k3, k4, xs = stages[0], stages[1], stages[2], stages[3], stages[4]
        work = np.empty(2 * net.dims.max())
        obs = np.empty(4)
        act = np.empty(1)
        theta_prev = theta_d_prev = 0.0  # unit delays, IC Theta0 = 0
        demand = 0.0
        for k in range(n):
            agent_step = k % every == 0
            if agent_step:
                observe(x, theta_prev, theta_d_prev, c, obs)
                mlp_act(net, obs, work, act)
                demand = offset + gain * act[0]
            w0 = wind[b, k]
            w1 = wind[b, k + 1] if (interpolate and k + 1 < n) else w0
            rec = advance(
                x, mem, w0, w1, demand, False, c, cp, ct, dt, substeps, k1, k2, k3, k4, xs
            )
            if agent_step:
                theta_prev, theta_d_prev = rec[0], rec[5]
            _record(out, b, k, rec)
    return out


class WindTurbine(GridSystem):
    """The ``wt-t`` closed loop. Input ``vin`` (wind speed, m/s); outputs (on the grid):

    ``theta`` (filtered blade pitch, deg: the spec signal), ``Omega`` (rotor speed, rpm),
    ``omega_g`` (filtered generator speed, rpm), ``Mg`` (generator torque after rate limit
    and saturation, N m), ``region`` (of the torque law: 1, 1.5, 2, 2.5, 3), ``theta_d``
    (rate-limited pitch command, deg), ``theta_a`` (actuated pitch, deg), ``xT`` (tower-top
    displacement, m), ``v_rel`` (wind relative to the tower top, m/s), and the model's
    outport names ``Out1`` = region, ``Out2`` = Mg, ``Out3`` = theta_d, ``Out4`` = omega_g,
    ``Out5`` = Omega, ``Out6`` = theta.
    """

    #: The ``torque_controller`` this loop runs.
    TORQUE_CONTROLLER = "discon"

    def __init__(self, params: WTParams, name: str = "wt-t") -> None:
        p = params
        if p.torque_controller != self.TORQUE_CONTROLLER:
            raise ValueError(
                f"{name}: runs torque_controller={self.TORQUE_CONTROLLER!r}, got "
                f"{p.torque_controller!r} (the torque agent runs in wt-ddpg / wt-ppo)"
            )
        super().__init__(
            [InputSignal("vin", p.v_min, p.v_max)], OUTPUTS, p.horizon, p.dt, name=name
        )
        self.params = p
        self._c = _param_array(p)
        self._x0, self._mem0 = initial_state(p)

    def _args(self, u: NDArray[np.float64]) -> tuple[Any, ...]:
        """The kernels' common leading arguments for the input array ``u``."""
        p = self.params
        wind = np.ascontiguousarray(u[:, :, 0])
        return (
            wind, self._x0, self._mem0, self._c, CP_COEFFS, CT_COEFFS, p.dt, p.substeps,
            p.interpolate_wind,
        )  # fmt: skip

    def _signals(self, out: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        signals = dict(zip(OUTPUTS[:_N_BASE], out, strict=True))
        for alias, name in _ALIASES.items():
            signals[alias] = signals[name]
        return signals

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        return self._signals(_simulate_batch(*self._args(u)))

    def simulate_wind(self, times: ArrayLike, speeds: ArrayLike) -> Trace:
        """Simulate one wind series ``speeds`` (m/s) given at ``times`` (s), linearly
        interpolated onto the grid (held beyond its ends); values outside [v_min, v_max]
        are allowed."""
        t = np.asarray(times, dtype=np.float64)
        v = np.asarray(speeds, dtype=np.float64)
        if t.ndim != 1 or t.shape != v.shape or t.size < 1 or np.any(np.diff(t) <= 0):
            raise ValueError("wt-t: times and speeds must be equal-length 1-D, times increasing")
        return self.simulate(np.interp(self.times, t, v)[None, :, None])


class WindTurbineDRL(WindTurbine):
    """The WT loop under a trained torque agent (``wt-ddpg``, ``wt-ppo``): the agent, every
    ``agent_ts`` on :func:`observe`'s observation, commands the generator torque (its action
    box mapped by :func:`action_map`) through the torque rate limiter and saturation; the
    pitch PI keeps its extra cap ``pitch_cap``; the outputs are those of :class:`WindTurbine`
    (``region``: the DISCON law's region of the state, a diagnostic)."""

    TORQUE_CONTROLLER = "agent"

    def __init__(self, params: WTParams, agent_id: str) -> None:
        super().__init__(params, name=agent_id)
        self.agent, self.agent_info = load_agent(agent_id)
        self._every = round(params.agent_ts / params.dt)
        self._map = action_map(float(self.agent.low[0]), float(self.agent.high[0]))

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        out = _simulate_batch_drl(*self._args(u), self.agent, self._every, *self._map)
        return self._signals(out)


# -- registration -------------------------------------------------------------------------


def drl_params() -> WTParams:
    """The RL models' parameters: :class:`WTParams` with ``pitch_cap`` = :data:`DRL_PITCH_CAP`
    and ``torque_controller = "agent"``."""
    return WTParams(pitch_cap=DRL_PITCH_CAP, torque_controller="agent")


_INPUT_TEXT = "input: wind speed vin in [8, 16] m/s, 9 pieces of 70 s over 630 s. "
_SPECS_TEXT = (
    "S1: filtered pitch theta <= 14.2 deg on [30, 630] (the RQ2 requirement; S1-rq2 = Breach "
    "phi1 on Out6); WT1..WT4 are the Breach strings phi1..phi4 verbatim."
)

_CONTROLLERS = {
    "t": "Simplified NREL 5 MW wind turbine (ARCH-COMP WT) under gain-scheduled pitch PI and "
    "the DISCON torque law; ",
    "ddpg": "Simplified NREL 5 MW wind turbine (ARCH-COMP WT) under the DDPG torque agent "
    "(torque in [21, 47.4] kN m every 0.1 s) and the pitch PI capped at 0.24 rad; ",
    "ppo": "Simplified NREL 5 MW wind turbine (ARCH-COMP WT) under the PPO torque agent "
    "(torque in [21, 47.4] kN m every 0.1 s) and the pitch PI capped at 0.24 rad; ",
}


def _benchmark(id: str, system: WindTurbine) -> Benchmark:
    """A WT entry: the RQ2 inputs and the specs shared by every controller."""
    p = system.params
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(p.n_cp)),
        spec_texts={
            "S1": "alw_[30,630] (theta[t] <= 14.2)",
            "S1-rq2": "always_[30, 630](Out6[t] <= 14.2)",
            "S2": "alw_[30,630] (theta[t] == 0)",
            "S3": "ev_[30,630] alw_[0,500] (theta[t] <= 14)",
            "S4": "alw_[30,630] ((theta[t] > 14) -> ev_[0,5] (theta[t] <= 14))",
            "WT1": "always_[30, 630](Out6[t] <= 14.2)",
            "WT2": "always_[30, 630]((Out4[t] >= 21000) and (Out4[t] <= 47500))",
            "WT3": "always_[30, 630](Out5[t] <= 14.3)",
            "WT4": "always_[30, 630](ev_[0,5](abs(Out6[t] - Out1[t]) <= 1.6))",
        },
        description=_CONTROLLERS[id.split("-")[1]] + _INPUT_TEXT + _SPECS_TEXT,
        params=p,
    )


def make_wt_t(**overrides: Any) -> Benchmark:
    """The ``wt-t`` entry; ``overrides`` replace fields of :class:`WTParams`."""
    p = replace_params(WTParams(), overrides, benchmark="wt-t")
    return _benchmark("wt-t", WindTurbine(p))


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (:func:`drl_params`, overridable)."""

    def build(p: WTParams) -> Benchmark:
        return _benchmark(agent_id, WindTurbineDRL(p, agent_id))

    return params_factory(agent_id, drl_params, build)


register("wt-t", make_wt_t)
register_trained({a: _drl_factory(a) for a in ("wt-ddpg", "wt-ppo")})
