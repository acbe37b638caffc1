"""``afc-t``: Toyota's abstract fuel control (AFC) under its traditional PI + feed-forward loop,
and the same plant under the paper's DRL agents.

Plant (Jin et al., HSCC 2014, polynomial variant). Inputs: pedal angle ``Pedal_Angle`` (deg)
and engine speed ``Engine_Speed`` (rpm). States: throttle lag ``theta_f`` (deg), manifold
pressure ``p_m`` (bar), fuel-film (puddle) mass ``m_p`` (g), exhaust A/F filter ``x1``, A/F
sensor ``x2`` and the history of the cylinder A/F for the transport delay::

    d theta_f/dt = (PA - theta_f) / 0.1,            theta = clip(theta_f, 0, 90)
    N = clip(ES, 900, 1100) rpm,  omega = N pi / 30 rad/s
    f(theta) = 2.821 - 0.05231 theta + 0.10299 theta^2 - 0.00063 theta^3
    pr = min(p_m / p_a, p_a / p_m),  g = 2 sqrt(pr - pr^2) if pr >= 0.5 else 1
    mdot_af = f(theta) g sign(p_a - p_m)                                     g/s
    mdot_c = pump_tol (-0.366 + 0.08979 w p_m - 0.0337 w p_m^2 + 0.0001 w^2 p_m)   g/s
    d p_m/dt = 0.41328 (mdot_af - mdot_c),  c = pi mdot_c / omega  (air charge, g)
    x = kappa_tol K(N, c),  tau_ww = tau_ww_tol T_ww(N, c)
    d m_p/dt = (1 - x) F_c - m_p / tau_ww,  mdot_f = x F_c + m_p / tau_ww
    AF_cyl = mdot_c / mdot_f,  AF_d(t) = AF_cyl(t - D(N, c))
    d x1/dt = 10 (AF_d - x1),  d x2/dt = 50 (x1 - x2),  AF = x2

``K``, ``T_ww`` and ``D`` are the model's 5 x 4 lookup tables, bilinear with linear
extrapolation (Simulink's default; N < 1000 rpm is always extrapolated for K and T_ww).
Initial state: theta_f = 0, p_m = 0.982, m_p = 0.0112, x1 = x2 = 14.7, delay output 14.7
before history exists.

Controller (``AF_Controller``, 10 ms ticks at t = 0.01 k, k >= 1; fuel 0.1726 g/s before).
Modes: start-up (open loop while the tick timer is below 10 s), normal (closed loop),
power (theta >= 70 deg switches on, < 50 off; AFref = 12.5 in normal + power) and sensor
failure (``af_meas <= -1``, measured AF becomes -1 from ``fault_time`` = 50 s on). Mode 1
(failure, start-up or power) is feed-forward only, mode 0 adds the PI trim. Each tick:
air-charge estimator ``mhat = pump(w, phat)``, ``phat += 0.01 * 0.41328 (MAF_meas - mhat)``
(unit delay IC 0.982), ``F_ff = mhat / AFref``; PI ``e = af_meas - AFref``,
``I += ki 0.01 e``, ``trim = kp e + I`` (kp = 0.04, ki = 0.14, held while disabled);
``F_cmd = clip(F_ff max(1 + trim, 0), 0.13, 1.66)``, plant fuel ``fuel_inj_tol F_cmd``,
held (ZOH) until the next tick.

Numerics and modelling choices (the reference card leaves these open):

* **Semi-implicit splitting, ``substeps`` steps per 10 ms tick** (default 5, h = 2 ms;
  the artifact runs ode15s with MaxStep 10 ms). Per step: the throttle lag and the fuel
  film are advanced exactly (linear ODEs with the lookups frozen over the step); ``p_m`` by
  **BDF2** (backward Euler on the first step), solving the monotone scalar equation
  ``p = p_old + h 0.41328 (mdot_af(p) - mdot_c(p))`` by bracketed Newton/bisection (the
  bracket follows from the monotonicity; stable through the infinite slope of ``g`` at
  ``p_m = 1`` bar, where explicit schemes diverge); ``x1``, ``x2`` by the trapezoidal rule.
  Halving the step changes mu by < 1e-3 (tested).
* **Transport delay** read as ``AF_cyl(t - D(N(t), c(t)))`` (Simulink's "variable time
  delay" reading) from the history at the step times, linearly interpolated; the
  "variable transport delay" block differs only around steps of N or c. D is clipped to
  [0, 10] s (``MaximumDelay``).
* Inputs are held over each 0.1 s grid interval; the controller samples them at its ticks.
  The normal-mode timer is the tick count (``0.01 k >= 10`` with a 1e-9 tolerance, i.e.
  closed loop from the tick at t = 10 s), not a floating accumulation.
* Single-precision casts of the controller signals are ignored (card: ~1e-7 relative).
* Tolerance gains (all 1 by default) are parameters: fuel injector, MAF sensor, AF sensor,
  pumping (plant only: the estimator keeps the nominal polynomial), kappa, tau_ww.

DRL loops (``afc-ddpg``, ``afc-ppo``, ``afc-a2c``, registered when their weights ship; card
§6). The agent acts every ``agent_ts`` (0.1 s) from t = 0 on ``[omega, theta, MAF, af_meas,
AFref, AF, mu^-]`` (:func:`observe`; DDPG reads the first six), ``mu^-`` being mu one
controller tick earlier (the model's Memory block); its action, saturated to ``[0.13, 1.66]``
g/s, is the fuel entering the wall wetting (no injector tolerance) until the next sample,
while the traditional controller keeps running in the background (its ``AFref`` and
``mode`` are the outputs). The plant, the controller tick and the observation are the
compiled functions :func:`initial_state`, :func:`plant_tick`, :func:`controller_tick`,
:func:`advance`, :func:`set_fuel`, :func:`observe`, shared by both closed loops and the
gymnasium environment :mod:`stlfalsify.rl.envs.afc`.

Hybrids (``afc-hs``, ``afc-hr0.1``, ``afc-hr1``, ``afc-ha``, RQ3, card §7; registered when
``afc-ddpg`` ships): the traditional controller (A) ticks every 10 ms as always and the DDPG
agent (B, six observations) acts every ``agent_ts``; at every controller tick the plant fuel
is the traditional ``fuel_inj_tol F_cmd`` when ``mu^- < 0.12`` (``hs``, ``switch_mu``), when a
draw held for 0.1 s or 1 s is positive (``hr``: the same sequence in every simulation, as
with the artifact's fixed seed 0), or the mean of the two (``ha``); the agent's saturated
action bypasses the injector tolerance as in the DRL loops
(:mod:`~stlfalsify.systems.controllers.hybrid`).

Requirements. ``mu = |AF - AFref| / AFref``. ``S1``-``S4`` are the paper's Table 2 on
[0, 30] (the horizon): ``S2`` (``mu == 0``) is a metric, ``S3``'s inner window is truncated at
the horizon (the monitor's default); ``S5`` is undefined for AFC. ``S1-rq2`` is the artifact's
Breach string verbatim, the spec behind the RQ2 table (equivalent to S1 up to strictness
while AFref = 14.7, which holds for every input since the power mode needs theta >= 70).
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
from stlfalsify.systems.controllers.mlp import MLP, mlp_act
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)


@dataclass(frozen=True)
class AFCParams:
    """Parameters of ``afc-t`` (bar, g, g/s, deg, rpm, s)."""

    # plant
    tau_throttle: float = 0.1  # s, throttle actuator lag
    p_atm: float = 1.0  # bar, ambient pressure
    rt_over_vm: float = 0.41328  # bar/g, manifold gain RT/V_m
    pm0: float = 0.982  # bar, initial manifold pressure
    mp0: float = 0.0112  # g, initial fuel-puddle mass
    af0: float = 14.7  # initial exhaust filter / sensor state and delay initial output
    k_exhaust: float = 10.0  # 1/s, exhaust A/F filter
    k_sensor: float = 50.0  # 1/s, A/F sensor
    max_delay: float = 10.0  # s, transport-delay limit
    fuel_inj_tol: float = 1.0
    maf_sensor_tol: float = 1.0
    af_sensor_tol: float = 1.0
    pump_tol: float = 1.0
    kappa_tol: float = 1.0
    tau_ww_tol: float = 1.0
    fault_time: float = 50.0  # s, A/F sensor failure (beyond the horizon)
    # controller
    kp: float = 0.04  # 1 / (A/F unit), PI proportional gain
    ki: float = 0.14  # 1 / (A/F unit s), PI integral gain
    fuel0: float = 0.1726  # g/s, power-on fuel command
    fuel_min: float = 0.13  # g/s
    fuel_max: float = 1.66  # g/s
    af_ref: float = 14.7  # stoichiometric reference
    af_ref_power: float = 12.5  # reference in power mode
    normal_mode_start: float = 10.0  # s, end of the open-loop start-up
    power_on: float = 70.0  # deg, power mode on (theta >= power_on)
    power_off: float = 50.0  # deg, stays on while theta >= power_off
    # inputs and numerics
    pedal_min: float = 8.8  # deg (RQ2 range)
    pedal_max: float = 61.1  # deg
    speed_min: float = 900.0  # rpm
    speed_max: float = 1100.0  # rpm
    horizon: float = 30.0  # s
    dt: float = 0.1  # s, grid and output sample period
    controller_ts: float = 0.01  # s, controller period
    substeps: int = 5  # plant steps per controller period (h = 2 ms)
    agent_ts: float = 0.1  # s, DRL agent sample time (a multiple of controller_ts)

    def __post_init__(self) -> None:
        for f in fields(self):
            if not np.isfinite(getattr(self, f.name)):
                raise ValueError(f"afc-t: {f.name} must be finite, got {getattr(self, f.name)}")
        for name in (
            "tau_throttle",
            "p_atm",
            "rt_over_vm",
            "pm0",
            "k_exhaust",
            "k_sensor",
            "af_ref",
            "af_ref_power",
            "controller_ts",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"afc-t: {name} must be positive, got {getattr(self, name)}")
        if not (
            self.fuel_min <= self.fuel_max
            and self.pedal_min <= self.pedal_max
            and self.speed_min <= self.speed_max
        ):
            raise ValueError("afc-t: need fuel_min <= fuel_max and ordered input ranges")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"afc-t: substeps must be a positive int, got {self.substeps!r}")
        ticks = self.dt / self.controller_ts
        if ticks < 1 or abs(ticks - round(ticks)) > 1e-9 * ticks:
            raise ValueError("afc-t: dt must be a multiple of controller_ts")
        every = self.agent_ts / self.controller_ts
        if every < 1 or abs(every - round(every)) > 1e-9 * every:
            raise ValueError(
                f"afc-t: agent_ts must be a multiple of controller_ts, got {self.agent_ts}"
            )

    @property
    def ticks_per_sample(self) -> int:
        """Controller ticks per grid step."""
        return round(self.dt / self.controller_ts)

    @property
    def ticks_per_agent_sample(self) -> int:
        """Controller ticks per DRL agent sample."""
        return round(self.agent_ts / self.controller_ts)


@dataclass(frozen=True)
class AFCHybridParams(AFCParams):
    """Parameters of the hybrids (``afc-hs``, ``afc-hr0.1``, ``afc-hr1``, ``afc-ha``; card §7):
    those of :class:`AFCParams` and the switch: ``switch_threshold`` (``switch_mu``: the
    traditional controller acts while ``mu^- < switch_threshold``), ``switch_seed`` and
    ``switch_per_simulation`` (the random rule's seed, the same switching sequence in every
    simulation unless ``switch_per_simulation``;
    :func:`~stlfalsify.systems.controllers.hybrid.simulation_seeds`)."""

    switch_threshold: float = 0.12  # switch_mu of the scenario rule
    switch_seed: int = 0  # the Uniform Random Number block's seed
    switch_per_simulation: bool = False  # the artifact's seed is fixed (card §7, §10.7)

    def __post_init__(self) -> None:
        check_switch_seed(self.switch_seed, "afc hybrid")
        super().__post_init__()


#: The agent of every AFC hybrid (card §7: DDPG, six observations).
HYBRID_AGENT = "afc-ddpg"


# -- lookup tables (rows: N in rpm, columns: air charge c in g) --------------------------

_WW_N = np.array([1000.0, 1500.0, 2000.0, 2500.0, 3000.0])
_WW_C = np.array([0.1, 0.2, 0.3, 0.4])
_KAPPA = np.array(
    [  # "1-Kappa": fraction injected straight into the cylinder
        [0.80, 0.70, 0.66, 0.60],
        [0.70, 0.66, 0.66, 0.60],
        [0.70, 0.65, 0.63, 0.60],
        [0.80, 0.73, 0.66, 0.60],
        [0.90, 0.85, 0.80, 0.70],
    ]
)
_TAU_WW = np.array(
    [  # s
        [0.40, 0.22, 0.20, 0.35],
        [0.30, 0.22, 0.22, 0.30],
        [0.35, 0.40, 0.50, 0.45],
        [0.30, 0.35, 0.40, 0.50],
        [0.20, 0.50, 0.35, 0.40],
    ]
)
_D_N = np.array([800.0, 1000.0, 1500.0, 2000.0, 3000.0])
_D_C = np.array([0.05, 0.15, 0.2, 0.25])
_DELAY = np.array(
    [  # s
        [0.80, 0.40, 0.30, 0.25],
        [0.60, 0.30, 0.25, 0.20],
        [0.40, 0.20, 0.20, 0.20],
        [0.30, 0.20, 0.20, 0.20],
        [0.20, 0.20, 0.20, 0.20],
    ]
)

_PLANT_FIELDS = (
    "tau_throttle",
    "p_atm",
    "rt_over_vm",
    "pm0",
    "mp0",
    "af0",
    "k_exhaust",
    "k_sensor",
    "max_delay",
    "fuel_inj_tol",
    "maf_sensor_tol",
    "af_sensor_tol",
    "pump_tol",
    "kappa_tol",
    "tau_ww_tol",
    "fault_time",
)
(
    _TAUT,
    _PA,
    _RTV,
    _PM0,
    _MP0,
    _AF0,
    _KX1,
    _KX2,
    _DMAX,
    _FINJ,
    _FMAF,
    _FAF,
    _FPUMP,
    _FKAP,
    _FTAU,
    _TFAULT,
) = range(len(_PLANT_FIELDS))
_CTRL_FIELDS = (
    "kp",
    "ki",
    "fuel0",
    "fuel_min",
    "fuel_max",
    "af_ref",
    "af_ref_power",
    "normal_mode_start",
    "power_on",
    "power_off",
    "controller_ts",
)
_KP, _KI, _F0, _FMIN, _FMAX, _AFR, _AFRP, _TNORM, _PON, _POFF, _TS = range(len(_CTRL_FIELDS))

OUTPUTS = ("AF", "mu", "AFref", "AF_cyl", "pm", "theta", "maf", "mc", "fuel", "mode")
#: Outputs of the hybrids: :data:`OUTPUTS` (``fuel`` the applied fuel) and ``controller``, the
#: traditional controller's weight in it at the grid sample's tick (1: the traditional
#: controller acted, 0: DDPG, 0.5: the average).
HYBRID_OUTPUTS = (*OUTPUTS, "controller")


def _array(p: AFCParams, names: tuple[str, ...]) -> NDArray[np.float64]:
    return np.array([float(getattr(p, n)) for n in names], dtype=np.float64)


def plant_array(p: AFCParams) -> NDArray[np.float64]:
    """The plant parameters as the compiled functions take them."""
    return _array(p, _PLANT_FIELDS)


def controller_array(p: AFCParams) -> NDArray[np.float64]:
    """The controller parameters (and its period) as the compiled functions take them."""
    return _array(p, _CTRL_FIELDS)


# -- plant functions --------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def throttle_flow_poly(theta):
    """``f(theta)``, g/s."""
    return 2.821 - 0.05231 * theta + 0.10299 * theta**2 - 0.00063 * theta**3


@njit(cache=True, error_model="numpy")
def pumping_poly(omega, pm):
    """Nominal cylinder air flow ``mdot_c(omega, p_m)``, g/s (no pump tolerance)."""
    return -0.366 + 0.08979 * omega * pm - 0.0337 * omega * pm * pm + 0.0001 * omega * omega * pm


@njit(cache=True, error_model="numpy")
def throttle_flow(theta, pm, pa):
    """``(mdot_af, d mdot_af / d p_m)``: throttle mass flow (g/s) and its slope."""
    f = throttle_flow_poly(theta)
    if pm <= pa:
        pr, dpr, sgn = pm / pa, 1.0 / pa, 1.0
    else:
        pr, dpr, sgn = pa / pm, -pa / (pm * pm), -1.0
    if pr < 0.5:
        return f * sgn, 0.0
    q = max(pr - pr * pr, 0.0)
    g = 2.0 * np.sqrt(q)
    dg = (1.0 - 2.0 * pr) / np.sqrt(q) if q > 1e-300 else -1e150
    return f * g * sgn, f * sgn * dg * dpr


@njit(cache=True, error_model="numpy")
def lookup2(rows, cols, table, r, c):
    """Bilinear interpolation of ``table`` at ``(r, c)`` with linear extrapolation."""
    i = 0
    while i < rows.size - 2 and r >= rows[i + 1]:
        i += 1
    j = 0
    while j < cols.size - 2 and c >= cols[j + 1]:
        j += 1
    wr = (r - rows[i]) / (rows[i + 1] - rows[i])
    wc = (c - cols[j]) / (cols[j + 1] - cols[j])
    lo = table[i, j] + wc * (table[i, j + 1] - table[i, j])
    hi = table[i + 1, j] + wc * (table[i + 1, j + 1] - table[i + 1, j])
    return lo + wr * (hi - lo)


@njit(cache=True, error_model="numpy")
def _net(theta, omega, pm, plant):
    """``(mdot_af - mdot_c, its slope in p_m)``."""
    maf, dmaf = throttle_flow(theta, pm, plant[_PA])
    tol = plant[_FPUMP]
    mc = tol * pumping_poly(omega, pm)
    dmc = tol * (0.08979 * omega - 2.0 * 0.0337 * omega * pm + 0.0001 * omega * omega)
    return maf - mc, dmaf - dmc


@njit(cache=True, error_model="numpy")
def implicit_pressure(p_old, theta, omega, h, plant):
    """Implicit manifold pressure: the root of ``p - p_old - h k net(p) = 0``.

    Backward Euler for ``(p_old, h)`` = ``(p_n, h)``; BDF2 for
    ``((4 p_n - p_{n-1}) / 3, 2 h / 3)``.

    ``net`` decreases in ``p`` (throttle flow falls, pumping rises), so the root lies
    between ``p_old`` and ``p_old + h k net(p_old)``; bracketed Newton with bisection.
    """
    hk = h * plant[_RTV]
    n0, _ = _net(theta, omega, p_old, plant)
    if n0 == 0.0:
        return p_old
    lo, hi = min(p_old, p_old + hk * n0), max(p_old, p_old + hk * n0)
    p = p_old + hk * n0  # explicit guess, the far end of the bracket
    for _ in range(100):
        n, dn = _net(theta, omega, p, plant)
        res = p - p_old - hk * n
        if res > 0.0:
            hi = p
        else:
            lo = p
        if hi - lo <= 1e-14 * max(1.0, abs(p)) or res == 0.0:
            break
        der = 1.0 - hk * dn
        p_new = p - res / der if der > 0.0 else 0.5 * (lo + hi)
        if not (lo < p_new < hi):
            p_new = 0.5 * (lo + hi)
        if abs(p_new - p) <= 1e-15 * max(1.0, abs(p)):
            p = p_new
            break
        p = p_new
    return p


@njit(cache=True, error_model="numpy")
def _history_mean(hl, hr, a, b, before):
    """Mean of the cylinder A/F history over ``[a, b]`` (in steps; ``before`` for s < 0).

    On ``[j, j + 1]`` the history is linear from ``hr[j]`` (value just after step ``j``, after
    a controller tick's fuel change) to ``hl[j + 1]`` (value just before step ``j + 1``'s tick),
    so fuel jumps at the ticks stay jumps after the delay.
    """
    if b <= a:  # the delay grows as fast as time: the point value
        a = b
        if b < 0.0:
            return before
        j = min(int(np.floor(b)), hl.size - 2)
        return hr[j] + (b - j) * (hl[j + 1] - hr[j])
    total, lo = 0.0, a
    if lo < 0.0:
        total += (min(b, 0.0) - lo) * before
        lo = 0.0
    while lo < b:
        j = int(np.floor(lo))
        hi = min(b, j + 1.0)
        va = hr[j] + (lo - j) * (hl[j + 1] - hr[j])
        vb = hr[j] + (hi - j) * (hl[j + 1] - hr[j])
        total += 0.5 * (hi - lo) * (va + vb)
        lo = hi
    return total / (b - a)


# -- plant and controller, shared by the closed loops and the DRL environment ------------

#: Plant state (float64 vector): throttle lag ``theta_f`` and clipped throttle ``theta``
#: (deg), manifold pressure ``p_m`` and its value one step earlier (bar, BDF2), puddle mass
#: ``m_p`` (g), exhaust filter ``x1``, sensor ``x2`` (= AF), the delay's read position at the
#: last step (in plant steps), the number of plant steps taken, the cylinder air flow
#: ``mdot_c`` (g/s), the wall-wetting fraction ``x`` and time constant ``tau_ww`` (s) at the
#: current state, and ``mu`` one controller tick ago (the model's Memory block, 0 at t = 0).
S_THF, S_THETA, S_PM, S_PMPREV, S_MP, S_X1, S_X2, S_BACK, S_STEP, S_MC, S_KAP, S_TAU, S_MUPREV = (
    range(13)
)
N_STATE = 13
#: Controller state: estimator pressure ``phat`` (bar), PI integral, the latched normal /
#: power / failure flags (0 or 1), ``controller_mode``, ``AFref`` and ``F_cmd`` (g/s).
Z_PHAT, Z_INT, Z_NORMAL, Z_POWER, Z_FAIL, Z_MODE, Z_AFREF, Z_FCMD = range(8)
N_CTRL = 8
#: Length of the DRL observation ``[omega, theta, MAF, af_meas, AFref, AF, mu^-]``; the
#: 6-observation agents (DDPG) read the first six.
N_OBS = 7


@njit(cache=True, error_model="numpy")
def _speed(es):
    """``(N, omega)``: the saturated engine speed (rpm) and rad/s for the input ``es``."""
    nn = min(max(es, 900.0), 1100.0)
    return nn, nn * np.pi / 30.0


@njit(cache=True, error_model="numpy")
def _wall_wetting(state, nn, omega, plant):
    """Set ``mdot_c``, ``x`` and ``tau_ww`` at the state's ``p_m``; return the air charge c."""
    mc = plant[_FPUMP] * pumping_poly(omega, state[S_PM])
    c = np.pi * mc / omega
    state[S_MC] = mc
    state[S_KAP] = plant[_FKAP] * lookup2(_WW_N, _WW_C, _KAPPA, nn, c)
    state[S_TAU] = plant[_FTAU] * lookup2(_WW_N, _WW_C, _TAU_WW, nn, c)
    return c


@njit(cache=True, error_model="numpy")
def initial_state(state, z, es, plant, ctrl, h):
    """Write the card's initial plant ``state`` and controller state ``z`` (t = 0, engine
    speed input ``es`` in rpm, plant step ``h`` in s). The history's first value follows
    from the first fuel, :func:`set_fuel`."""
    state[S_THF] = 0.0
    state[S_THETA] = 0.0
    state[S_PM] = plant[_PM0]
    state[S_PMPREV] = plant[_PM0]
    state[S_MP] = plant[_MP0]
    state[S_X1] = plant[_AF0]
    state[S_X2] = plant[_AF0]
    state[S_STEP] = 0.0
    state[S_MUPREV] = 0.0
    nn, omega = _speed(es)
    c = _wall_wetting(state, nn, omega, plant)
    state[S_BACK] = -min(max(lookup2(_D_N, _D_C, _DELAY, nn, c), 0.0), plant[_DMAX]) / h
    z[Z_PHAT] = plant[_PM0]
    z[Z_INT] = 0.0
    z[Z_NORMAL] = z[Z_POWER] = z[Z_FAIL] = 0.0
    z[Z_MODE] = 1.0
    z[Z_AFREF] = ctrl[_AFR]
    z[Z_FCMD] = ctrl[_F0]


@njit(cache=True, error_model="numpy")
def set_fuel(state, hist, fuel):
    """A new plant fuel ``fuel`` (g/s) from now on: the cylinder A/F just after the current
    step (``hist``, the history's right values) jumps with it."""
    step = int(state[S_STEP])
    hist[step] = state[S_MC] / (state[S_KAP] * fuel + state[S_MP] / state[S_TAU])


@njit(cache=True, error_model="numpy")
def plant_tick(state, hist, hleft, pa, es, fuel, substeps, h, plant):
    """Advance the plant over one controller period: ``substeps`` steps of ``h`` s with the
    pedal ``pa`` (deg), engine speed ``es`` (rpm) and plant fuel ``fuel`` (g/s) held.

    Appends the cylinder A/F to the history (``hist``/``hleft``, right/left values per step;
    see :func:`_history_mean`)."""
    nn, omega = _speed(es)
    e_thr = np.exp(-h / plant[_TAUT])
    a1 = 0.5 * h * plant[_KX1]
    a2 = 0.5 * h * plant[_KX2]
    th_f, pm, pm_prev, mp = state[S_THF], state[S_PM], state[S_PMPREV], state[S_MP]
    x1, x2, back_old = state[S_X1], state[S_X2], state[S_BACK]
    step = int(state[S_STEP])
    theta = state[S_THETA]
    for _ in range(substeps):
        step += 1
        t = step * h
        th_f = pa + (th_f - pa) * e_thr
        theta = min(max(th_f, 0.0), 90.0)
        if step == 1:
            pm_new = implicit_pressure(pm, theta, omega, h, plant)
        else:
            pm_new = implicit_pressure(
                (4.0 * pm - pm_prev) / 3.0, theta, omega, 2.0 * h / 3.0, plant
            )
        pm_prev, pm = pm, pm_new
        state[S_PM] = pm
        c = _wall_wetting(state, nn, omega, plant)
        x, tau = state[S_KAP], state[S_TAU]
        m_inf = (1.0 - x) * fuel * tau
        mp = m_inf + (mp - m_inf) * np.exp(-h / tau)
        mf = x * fuel + mp / tau
        hist[step] = state[S_MC] / mf
        hleft[step] = hist[step]
        d = min(max(lookup2(_D_N, _D_C, _DELAY, nn, c), 0.0), plant[_DMAX])
        back = (t - d) / h
        # trapezoidal rule with the exact step mean of the delayed signal
        avg = _history_mean(hleft, hist, back_old, back, plant[_AF0])
        back_old = back
        x1_new = ((1.0 - a1) * x1 + 2.0 * a1 * avg) / (1.0 + a1)
        x2 = ((1.0 - a2) * x2 + a2 * (x1 + x1_new)) / (1.0 + a2)
        x1 = x1_new
    state[S_THF], state[S_THETA], state[S_PMPREV], state[S_MP] = th_f, theta, pm_prev, mp
    state[S_X1], state[S_X2], state[S_BACK], state[S_STEP] = x1, x2, back_old, step


@njit(cache=True, error_model="numpy")
def measured_af(x2, t, plant):
    """``af_meas`` at time ``t`` (s): ``AF_sensor_tol AF``, -1 once the sensor has failed."""
    return -1.0 if t >= plant[_TFAULT] - 1e-9 else plant[_FAF] * x2


@njit(cache=True, error_model="numpy")
def controller_tick(z, state, es, t_tick, plant, ctrl):
    """The 10 ms ``AF_Controller`` at the tick ``t_tick`` (s): mode logic, then the air-charge
    estimator, the PI and the fuel command ``z[Z_FCMD]`` (g/s, before the injector)."""
    _, omega = _speed(es)
    ts = ctrl[_TS]
    theta = state[S_THETA]
    maf, _ = throttle_flow(theta, state[S_PM], plant[_PA])
    maf_meas = plant[_FMAF] * maf
    af_meas = measured_af(state[S_X2], t_tick, plant)
    if t_tick >= ctrl[_TNORM] - 1e-9:
        z[Z_NORMAL] = 1.0
    power = theta >= (ctrl[_POFF] if z[Z_POWER] > 0.0 else ctrl[_PON])
    z[Z_POWER] = 1.0 if power else 0.0
    if af_meas <= -1.0:
        z[Z_FAIL] = 1.0
    normal = z[Z_NORMAL] > 0.0
    closed = not (z[Z_FAIL] > 0.0 or (not normal) or power)
    z[Z_MODE] = 0.0 if closed else 1.0
    af_ref = ctrl[_AFRP] if (normal and power) else ctrl[_AFR]
    z[Z_AFREF] = af_ref
    mhat = pumping_poly(omega, z[Z_PHAT])
    z[Z_PHAT] = z[Z_PHAT] + ts * plant[_RTV] * (maf_meas - mhat)
    mult = 1.0
    if closed:
        e = af_meas - af_ref
        z[Z_INT] += ctrl[_KI] * ts * e
        mult = max(1.0 + ctrl[_KP] * e + z[Z_INT], 0.0)
    z[Z_FCMD] = min(max(mhat / af_ref * mult, ctrl[_FMIN]), ctrl[_FMAX])


@njit(cache=True, error_model="numpy")
def advance(
    state, z, hist, hleft, pa, es, fuel, traditional, n_ticks, tick0, substeps, plant, ctrl
):
    """Run ``n_ticks`` controller periods from the tick ``tick0`` (t = ``tick0`` ticks) with
    the inputs ``pa`` (deg) and ``es`` (rpm) held.

    Each period: ``mu`` is remembered (``state[S_MUPREV]``, the Memory block), the plant
    advances, then the controller ticks. ``traditional``: the plant gets
    ``fuel_inj_tol F_cmd``, updated at every tick; else it gets ``fuel`` (g/s, the agent's
    held action) and the controller runs in the background (card §5). The closed loops and
    the DRL environment (:mod:`stlfalsify.rl.envs.afc`) share it.
    """
    ts = ctrl[_TS]
    h = ts / substeps
    for i in range(n_ticks):
        state[S_MUPREV] = abs(state[S_X2] - z[Z_AFREF]) / z[Z_AFREF]
        f = plant[_FINJ] * z[Z_FCMD] if traditional else fuel
        plant_tick(state, hist, hleft, pa, es, f, substeps, h, plant)
        controller_tick(z, state, es, (tick0 + i + 1) * ts, plant, ctrl)
        if traditional:
            set_fuel(state, hist, plant[_FINJ] * z[Z_FCMD])


@njit(cache=True, error_model="numpy")
def observe(state, z, es, t, plant, obs):
    """The DRL observation at time ``t`` (s) into ``obs`` (:data:`N_OBS`,): engine speed
    omega (rad/s), throttle theta (deg), measured MAF (g/s), ``af_meas``, ``AFref``, AF and
    ``mu^-`` (mu one tick ago)."""
    _, omega = _speed(es)
    maf, _ = throttle_flow(state[S_THETA], state[S_PM], plant[_PA])
    obs[0] = omega
    obs[1] = state[S_THETA]
    obs[2] = plant[_FMAF] * maf
    obs[3] = measured_af(state[S_X2], t, plant)
    obs[4] = z[Z_AFREF]
    obs[5] = state[S_X2]
    obs[6] = state[S_MUPREV]


@njit(cache=True, error_model="numpy")
def _write_outputs(out, b, k, state, z, hist, fuel, plant):
    """The grid sample ``k`` of simulation ``b`` (:data:`OUTPUTS`); ``fuel``: plant fuel."""
    x2, af_ref = state[S_X2], z[Z_AFREF]
    maf, _ = throttle_flow(state[S_THETA], state[S_PM], plant[_PA])
    out[0, b, k] = x2
    out[1, b, k] = abs(x2 - af_ref) / af_ref
    out[2, b, k] = af_ref
    out[3, b, k] = hist[int(state[S_STEP])]
    out[4, b, k] = state[S_PM]
    out[5, b, k] = state[S_THETA]
    out[6, b, k] = maf
    out[7, b, k] = state[S_MC]
    out[8, b, k] = fuel
    out[9, b, k] = z[Z_MODE]


# -- closed loops -----------------------------------------------------------------------


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch(pa_in, es_in, plant, ctrl, ticks, substeps):
    """Outputs ``(len(OUTPUTS), B, n)`` for pedal ``pa_in`` and speed ``es_in`` ``(B, n)``."""
    batch, n = pa_in.shape
    out = np.empty((len(OUTPUTS), batch, n))
    h = ctrl[_TS] / substeps
    n_hist = (n - 1) * ticks * substeps + 1
    for b in prange(batch):
        hist = np.empty(n_hist)  # right values (after a tick's fuel change)
        hleft = np.empty(n_hist)  # left values (index 0 is never read)
        state = np.empty(N_STATE)
        z = np.empty(N_CTRL)
        initial_state(state, z, es_in[b, 0], plant, ctrl, h)
        set_fuel(state, hist, plant[_FINJ] * z[Z_FCMD])
        for k in range(n):
            _write_outputs(out, b, k, state, z, hist, plant[_FINJ] * z[Z_FCMD], plant)
            if k == n - 1:
                break
            advance(
                state,
                z,
                hist,
                hleft,
                pa_in[b, k],
                es_in[b, k],
                0.0,
                True,
                ticks,
                k * ticks,
                substeps,
                plant,
                ctrl,
            )
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch_drl(pa_in, es_in, plant, ctrl, net, ticks, every, substeps):
    """Outputs ``(len(OUTPUTS), B, n)`` under the agent ``net`` (an :class:`MLP` on the
    first ``net.dims[0]`` entries of :func:`observe`), acting every ``every`` controller
    ticks from t = 0 (``ticks``: controller ticks per grid step); its action,
    saturated to ``[fuel_min, fuel_max]``, is the plant fuel until the next sample
    (no injector tolerance), and the traditional controller runs in the background."""
    batch, n = pa_in.shape
    out = np.empty((len(OUTPUTS), batch, n))
    ts = ctrl[_TS]
    h = ts / substeps
    n_hist = (n - 1) * ticks * substeps + 1
    for b in prange(batch):
        hist = np.empty(n_hist)
        hleft = np.empty(n_hist)
        state = np.empty(N_STATE)
        z = np.empty(N_CTRL)
        work = np.empty(2 * net.dims.max())
        obs = np.empty(N_OBS)
        act = np.empty(1)
        initial_state(state, z, es_in[b, 0], plant, ctrl, h)
        fuel = 0.0
        for k in range(n):
            for j in range(ticks):
                tick = k * ticks + j
                if tick % every == 0:
                    observe(state, z, es_in[b, k], tick * ts, plant, obs)
                    mlp_act(net, obs, work, act)
                    fuel = min(max(act[0], ctrl[_FMIN]), ctrl[_FMAX])
                    set_fuel(state, hist, fuel)
                if j == 0:
                    _write_outputs(out, b, k, state, z, hist, fuel, plant)
                    if k == n - 1:
                        break
                advance(
                    state,
                    z,
                    hist,
                    hleft,
                    pa_in[b, k],
                    es_in[b, k],
                    fuel,
                    False,
                    1,
                    tick,
                    substeps,
                    plant,
                    ctrl,
                )
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch_hybrid(
    pa_in, es_in, plant, ctrl, net: MLP, ticks, every, substeps, rule: SwitchRule, seeds
):
    """Outputs ``(len(HYBRID_OUTPUTS), B, n)`` under a hybrid of the traditional controller
    (A) and the agent ``net`` (B), card §7.

    The controller ticks in the background as in :func:`_simulate_batch_drl`, whose agent
    branch this is (the agent acts every ``every`` ticks on :func:`observe`'s first
    ``net.dims[0]`` entries, its action saturated to ``[fuel_min, fuel_max]`` and held). At
    every controller tick the plant fuel until the next tick is
    :func:`~stlfalsify.systems.controllers.hybrid.blend` of ``fuel_inj_tol F_cmd`` (the
    last tick's command) and the agent's action, with A's weight
    :func:`~stlfalsify.systems.controllers.hybrid.switch_weight` under ``rule`` at counter
    ``tick`` (a random ``rule.hold`` counts ticks) on the signal ``-mu^-`` (the scenario
    rule, ``rule.threshold = -switch_mu``: A while ``mu^- < switch_mu``); ``seeds`` (B,) are
    the switch seeds."""
    batch, n = pa_in.shape
    out = np.empty((len(HYBRID_OUTPUTS), batch, n))
    ts = ctrl[_TS]
    h = ts / substeps
    n_hist = (n - 1) * ticks * substeps + 1
    for b in prange(batch):
        hist = np.empty(n_hist)
        hleft = np.empty(n_hist)
        state = np.empty(N_STATE)
        z = np.empty(N_CTRL)
        work = np.empty(2 * net.dims.max())
        obs = np.empty(N_OBS)
        act = np.empty(1)
        initial_state(state, z, es_in[b, 0], plant, ctrl, h)
        fuel_rl = 0.0
        for k in range(n):
            for j in range(ticks):
                tick = k * ticks + j
                if tick % every == 0:
                    observe(state, z, es_in[b, k], tick * ts, plant, obs)
                    mlp_act(net, obs, work, act)
                    fuel_rl = min(max(act[0], ctrl[_FMIN]), ctrl[_FMAX])
                w = switch_weight(rule, seeds[b], tick, -state[S_MUPREV])
                fuel = blend(w, plant[_FINJ] * z[Z_FCMD], fuel_rl)
                set_fuel(state, hist, fuel)
                if j == 0:
                    _write_outputs(out, b, k, state, z, hist, fuel, plant)
                    out[len(OUTPUTS), b, k] = w
                    if k == n - 1:
                        break
                advance(
                    state,
                    z,
                    hist,
                    hleft,
                    pa_in[b, k],
                    es_in[b, k],
                    fuel,
                    False,
                    1,
                    tick,
                    substeps,
                    plant,
                    ctrl,
                )
    return out


class AbstractFuelControl(GridSystem):
    """The ``afc-t`` closed loop. Inputs ``Pedal_Angle`` (deg), ``Engine_Speed`` (rpm).

    Outputs (on the grid): ``AF`` (sensed A/F, the spec signal), ``mu``
    (``|AF - AFref| / AFref``), ``AFref``, ``AF_cyl`` (cylinder A/F before the delay),
    ``pm`` (bar), ``theta`` (deg), ``maf`` (throttle flow, g/s), ``mc`` (cylinder air flow,
    g/s), ``fuel`` (fuel to the plant after the injector tolerance, g/s) and ``mode``
    (1 = feed-forward only, 0 = with PI).
    """

    def __init__(
        self, params: AFCParams, outputs: tuple[str, ...] = OUTPUTS, name: str = "afc-t"
    ) -> None:
        p = params
        super().__init__(
            [
                InputSignal("Pedal_Angle", p.pedal_min, p.pedal_max),
                InputSignal("Engine_Speed", p.speed_min, p.speed_max),
            ],
            outputs,
            p.horizon,
            p.dt,
            name=name,
        )
        self.params = p
        self._plant = plant_array(p)
        self._ctrl = controller_array(p)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        out = _simulate_batch(
            np.ascontiguousarray(u[:, :, 0]),
            np.ascontiguousarray(u[:, :, 1]),
            self._plant,
            self._ctrl,
            self.params.ticks_per_sample,
            self.params.substeps,
        )
        return dict(zip(OUTPUTS, out, strict=True))


def _load_fuel_agent(agent_id: str) -> tuple[MLP, dict[str, Any]]:
    """The shipped agent ``agent_id`` and its metadata; raises ``ValueError`` unless it maps at
    most :data:`N_OBS` observations to one action (the fuel command)."""
    agent, info = load_agent(agent_id)
    if not (1 <= agent.n_obs <= N_OBS and agent.n_act == 1):
        raise ValueError(
            f"{agent_id}: the agent must map at most {N_OBS} observations to one action, "
            f"got {agent.n_obs} -> {agent.n_act}"
        )
    return agent, info


class AbstractFuelControlDRL(AbstractFuelControl):
    """The AFC loop under a trained agent (``afc-ddpg``, ``afc-ppo``, ``afc-a2c``): every
    ``agent_ts`` the agent's action, saturated to ``[fuel_min, fuel_max]`` g/s, is the fuel
    entering the wall wetting (the model's ``control_switch = 0``); the outputs are those of
    :class:`AbstractFuelControl` (``fuel`` is the saturated action, ``AFref`` and ``mode``
    those of the traditional controller running in the background)."""

    def __init__(self, params: AFCParams, agent_id: str) -> None:
        super().__init__(params, name=agent_id)
        self.agent, self.agent_info = _load_fuel_agent(agent_id)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch_drl(
            np.ascontiguousarray(u[:, :, 0]),
            np.ascontiguousarray(u[:, :, 1]),
            self._plant,
            self._ctrl,
            self.agent,
            p.ticks_per_sample,
            p.ticks_per_agent_sample,
            p.substeps,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class AbstractFuelControlHybrid(AbstractFuelControl):
    """The AFC loop under a hybrid (card §7) of the traditional controller (ticking every
    ``controller_ts`` as in :class:`AbstractFuelControl`) and the DDPG agent ``afc-ddpg``
    (every ``agent_ts``, saturated to ``[fuel_min, fuel_max]``); ``variant`` (a key of
    :data:`~stlfalsify.systems.controllers.hybrid.HYBRID_VARIANTS`) picks the plant fuel at
    every controller tick:

    * ``hs``: the traditional fuel while ``mu^- < switch_threshold`` (0.12), else DDPG's;
    * ``hr0.1`` / ``hr1``: the traditional fuel when a draw held for 0.1 s / 1 s is positive;
    * ``ha``: the mean of the two.

    Outputs :data:`HYBRID_OUTPUTS` (``AFref`` and ``mode`` the traditional controller's).
    """

    def __init__(self, params: AFCHybridParams, variant: str) -> None:
        super().__init__(params, HYBRID_OUTPUTS, f"afc-{variant}")
        self.variant = variant
        self.rule = switch_rule(
            variant, params.controller_ts, -params.switch_threshold, inclusive=False
        )
        self.agent, self.agent_info = _load_fuel_agent(HYBRID_AGENT)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch_hybrid(
            np.ascontiguousarray(u[:, :, 0]),
            np.ascontiguousarray(u[:, :, 1]),
            self._plant,
            self._ctrl,
            self.agent,
            p.ticks_per_sample,
            p.ticks_per_agent_sample,
            p.substeps,
            self.rule,
            simulation_seeds(u, p.switch_seed, p.switch_per_simulation),
        )
        return dict(zip(HYBRID_OUTPUTS, out, strict=True))


# -- registration -------------------------------------------------------------------------


def _benchmark(id: str, system: AbstractFuelControl, controller: str) -> Benchmark:
    """An AFC entry: the RQ2 inputs and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(5)),
        spec_texts={
            "S1": "alw_[0,30] (mu[t] <= 0.2)",
            "S1-rq2": "alw_[0,30] (AF[t] < 1.2*14.7 and AF[t] > 0.8*14.7)",
            "S2": "alw_[0,30] (mu[t] == 0)",
            "S3": "ev_[0,30] alw_[0,20] (mu[t] <= 0.1)",
            "S4": "alw_[0,30] (mu[t] > 0.1 => ev_[0,1] (mu[t] <= 0.1))",
        },
        description=(
            "Toyota abstract fuel control (throttle, manifold, wall wetting, delay, A/F "
            f"sensor) under {controller}; inputs Pedal_Angle in [8.8, 61.1] deg and "
            "Engine_Speed in [900, 1100] rpm, 5 pieces of 6 s each. S1: mu = |AF - 14.7| / "
            "14.7 <= 0.2 on [0, 30]; S1-rq2 is the Breach string (the RQ2 table)."
        ),
        params=system.params,
    )


def make_afc_t(**overrides: Any) -> Benchmark:
    """The ``afc-t`` entry; ``overrides`` replace fields of :class:`AFCParams`."""
    p = replace_params(AFCParams(), overrides, benchmark="afc-t")
    return _benchmark(
        "afc-t",
        AbstractFuelControl(p),
        "the 10 ms PI + feed-forward controller (open loop for 10 s)",
    )


#: Observations per agent (card §6): DDPG reads the first six of :func:`observe`.
AGENT_OBSERVATIONS = {"afc-ddpg": 6, "afc-ppo": 7, "afc-a2c": 7}


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`AFCParams`, overridable)."""

    def build(p: AFCParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        mu = ", delayed mu" if AGENT_OBSERVATIONS[agent_id] == 7 else ""
        return _benchmark(
            agent_id,
            AbstractFuelControlDRL(p, agent_id),
            f"the {algo} agent (fuel command in [0.13, 1.66] g/s every {p.agent_ts:g} s from "
            f"omega, theta, MAF, af_meas, AFref, AF{mu})",
        )

    return params_factory(agent_id, AFCParams, build)


def _hybrid_factory(variant: str) -> BenchmarkFactory:
    """The factory of the hybrid ``afc-<variant>`` (:class:`AFCHybridParams`, overridable)."""
    id = f"afc-{variant}"

    def build(p: AFCHybridParams) -> Benchmark:
        rule = rule_description(
            variant,
            f"the PI while mu^- < {p.switch_threshold:g}, else DDPG",
            "the mean of the PI's and DDPG's fuel",
            "the PI or DDPG",
            "a random draw",
        )
        return _benchmark(
            id,
            AbstractFuelControlHybrid(p, variant),
            f"a hybrid of the PI + feed-forward controller and the DDPG agent ({rule})",
        )

    return params_factory(id, AFCHybridParams, build)


register("afc-t", make_afc_t)
register_trained({a: _drl_factory(a) for a in AGENT_OBSERVATIONS})
register_trained({f"afc-{v}": _hybrid_factory(v) for v in HYBRID_VARIANTS}, needs=[HYBRID_AGENT])
