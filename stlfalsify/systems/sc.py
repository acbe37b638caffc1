"""``sc-t``: Yi Cao's steam condenser under its PI pressure controller (the SC benchmark).

Plant. A sealed condenser of volume ``volume`` receives steam at mass flow ``Fs`` (the
input, kg/s) and condenses it on a cooling-water circuit. States: condenser pressure ``P``
(kPa), cooling-water temperature ``Tw`` (°C), actuated cooling flow ``Fa`` (kg/s, first-order
actuator lag ``tau``) and measured pressure ``Pm`` (kPa, sensor lag ``tau / 2``)::

    dT_lm = (Tw - Tcw) / ln((Tc - Tcw) / (Tc - Tw))        log-mean temperature difference, K
    1/UA  = ua_a / Fa**0.8 + ua_b                           K/kW
    Q     = dT_lm / (1/UA),   Fc = Q / lambda(P)            kW, kg/s condensed
    dP/dt  = r_gas / volume * (Fs - Fc) * Tc(P)
    dTw/dt = (Q / cp_water + Fa (Tcw - Tw)) / m_cw
    dFa/dt = (clip(F_cw + u, f_min, f_max) - Fa) / tau
    dPm/dt = (P - Pm) / (tau / 2)

``Tc(P)`` (saturation temperature, °C) and ``lambda(P)`` (latent heat, kJ/kg) are the model's
steam tables on P = 50, 60, ..., 110 kPa, interpolated and extrapolated linearly (Simulink's
"Interpolation-Extrapolation" default). ``Tc`` enters the pressure equation in °C exactly as
the original model has it. The start ``P = 90``, ``Tw = 80``, ``Fa = F_cw``, ``Pm = 90`` with
``Fs = 4`` and a zero PI output is an exact equilibrium.

Controller. The legacy continuous-time Simulink ``PID Controller`` on ``e = Pm - P_ref``
(pressure too high raises the cooling flow): ``u = K e + (K / TI) ∫ e dt`` with
``K = 10.8 (kg/s)/kPa``, ``TI = 2.56 s``, ``TD = 0``, integrator from 0, no output limit and
no anti-windup; only the actuator saturation ``[f_min, f_max]`` on ``F_cw + u`` limits it.
The set-point steps from ``p_ref_initial`` to ``p_ref_final`` at ``p_ref_step_time``.

Numerics and modelling choices (the reference card leaves these open):

* **Continuous PI, integrated with the plant.** The traditional model is continuous (ode45)
  and the RQ1 models integrate the same continuous block with a fixed-step solver, so the PI
  state is a state of the RK4 right-hand side (:func:`~stlfalsify.systems.controllers.pid.pid_law`),
  not a sampled controller. A PI sampled at 0.1 s with zero-order hold is a different loop:
  it triples the steady oscillation (max ``|e|`` on [29.9, 35] of 0.34 kPa instead of 0.11 at
  ``Fs = 4``).
* **RK4, ``substeps`` steps per 0.1 s grid interval** (default 1). The card's fixed-step
  solver is unrecorded ("auto"); RK4 at 0.1 s matches an adaptive solver, explicit Euler does
  not. ``Fs`` and the set-point are held over each grid interval (the set-point step falls on
  a grid point in both schedules).
* **Set-point 90 -> 87 kPa at 2 s by default** (the paper's Table 2, the RQ1 models and the
  specs' band 87 ± 0.5). The RQ2 model of the artifact steps to 85 kPa at 10 s instead
  (:data:`ARTIFACT_MDL_SETPOINT`, pass it to ``make``): then S1-rq2 fails for every input, which
  is the paper's 30/30 falsified at the first simulation.
* **RQ1 input path** ``input_delay`` (s, default 0): the RQ1 models pass ``Fs`` through a
  slow-to-fast Rate Transition in a multitasking model, a unit delay of one 5 s sample with
  initial output 0. ``input_delay = 5`` reproduces it (``Fs = 0`` on [0, 5), then the input
  5 s late); this start-up without steam is what makes the PID fail S1 in RQ1.
* **Log-mean guard**: both temperature differences are floored at 1e-6 K and equal ones use
  their common value (the formula's limit), so a zero-steam start cannot take a log of a
  non-positive number; ``Fa`` is floored at 1e-12 kg/s in ``Fa**0.8``.
* The "Input Step Test" offset of the model is 0 and is left out.

Requirements. ``S1``, ``S2``, ``S3`` are the paper's Table 2 on ``error = Pm - P_ref``;
``S1-rq2`` is the artifact's Breach string verbatim (the band 86.5 <= ``Out4`` <= 87.5 with
the set-point 87 hard-coded; S-TaLiRo's predicates are the same band), the spec behind the
paper's RQ2 table; ``S1-rq1`` is the RQ1 script's window (samples from t = 29.9 s). S3's
inner window ``[t, t + 4]`` is truncated at the 35 s horizon (the monitor's default).
``S2`` (``|error| == 0``) is a metric: its robustness is minus the largest error. S4 and S5
are not defined for SC.

DRL loops (``sc-ddpg``, ``sc-ppo``, ``sc-a2c``, registered when their weights ship). The same
plant (:func:`plant_rhs`, integrated by :func:`advance`, the function the DRL environment
:mod:`stlfalsify.rl.envs.sc` steps) under a trained agent instead of the PI: every
``agent_ts`` the agent reads ``[Tw, Fa, Q, Pm, Pm - P_ref]`` (:func:`observe`) and its action,
limited to ``[agent_u_min, agent_u_max]`` (the model's Saturation block), is the offset ``u``
added to ``F_cw``; ``u`` and the command ``clip(F_cw + u)`` are held until the next sample
(zero-order hold), the plant is integrated by RK4 in between. The outputs are those of the
traditional loop, ``u`` being the agent's saturated action.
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
from stlfalsify.systems.controllers.mlp import mlp_act
from stlfalsify.systems.controllers.pid import STATE_SIZE, PIDParams, pid_law
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)

#: Set-point schedule of the artifact's RQ2 model ``SC_T.mdl`` (internal name ``SC_PID``).
ARTIFACT_MDL_SETPOINT = {"p_ref_final": 85.0, "p_ref_step_time": 10.0}


@dataclass(frozen=True)
class SCParams:
    """Parameters of ``sc-t`` (units as in the model: kPa, °C, kg/s, kW, s)."""

    volume: float = 3.0  # m³, condenser volume
    m_cw: float = 500.0  # kg, cooling-water hold-up
    tau: float = 1.0  # s, actuator time constant (the sensor's is tau / 2)
    f_cw: float = 107.8880952381  # kg/s, nominal cooling-water flow
    t_cw: float = 60.0  # °C, inlet cooling-water temperature
    ua_a: float = 0.0872924756541668  # K/kW (kg/s)^0.8, 1/UA = ua_a / Fa^0.8 + ua_b
    ua_b: float = 0.00073786772008033  # K/kW
    r_gas: float = 0.461526  # kJ/(kg K), gas constant of steam
    cp_water: float = 4.2  # kJ/(kg K)
    f_min: float = 0.0  # kg/s, cooling-flow saturation
    f_max: float = 200.0  # kg/s
    p0: float = 90.0  # kPa, initial pressure (and measured pressure)
    t_w0: float = 80.0  # °C, initial cooling-water temperature
    kp: float = 10.8  # (kg/s)/kPa, PI gain K
    ti: float = 2.56  # s, integral time TI (integral gain K / TI)
    p_ref_initial: float = 90.0  # kPa, set-point before the step
    p_ref_final: float = 87.0  # kPa, set-point after the step
    p_ref_step_time: float = 2.0  # s
    fs_min: float = 3.99  # kg/s, steam-flow input range
    fs_max: float = 4.01  # kg/s
    input_delay: float = 0.0  # s, RQ1 Rate Transition delay (5.0), Fs = 0 before it
    horizon: float = 35.0  # s
    dt: float = 0.1  # s, grid and output sample period
    substeps: int = 1  # RK4 steps per grid interval
    agent_ts: float = 0.1  # s, DRL agent sample time (DRL entries only; a multiple of dt)
    agent_u_min: float = -1200.0  # kg/s, the DRL loop's Saturation on the agent's action
    agent_u_max: float = 500.0  # kg/s

    def __post_init__(self) -> None:
        for f in fields(self):
            if not np.isfinite(getattr(self, f.name)):
                raise ValueError(f"sc-t: {f.name} must be finite, got {getattr(self, f.name)}")
        for name in ("volume", "m_cw", "tau", "f_cw", "ua_a", "r_gas", "cp_water", "kp", "ti"):
            if not getattr(self, name) > 0:
                raise ValueError(f"sc-t: {name} must be positive, got {getattr(self, name)}")
        if not (self.f_min < self.f_max and self.fs_min <= self.fs_max):
            raise ValueError("sc-t: need f_min < f_max and fs_min <= fs_max")
        if not self.agent_u_min < self.agent_u_max:
            raise ValueError("sc-t: need agent_u_min < agent_u_max")
        ratio = self.agent_ts / self.dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"sc-t: agent_ts must be a multiple of dt, got {self.agent_ts}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"sc-t: substeps must be a positive int, got {self.substeps!r}")
        steps = self.input_delay / self.dt
        if self.input_delay < 0 or abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ValueError(
                f"sc-t: input_delay must be a multiple of dt >= 0, got {self.input_delay}"
            )

    def pid(self) -> PIDParams:
        """The PI controller: gain ``kp``, integral gain ``kp / ti``, no limits."""
        return PIDParams(p=self.kp, i=self.kp / self.ti)


# -- plant --------------------------------------------------------------------------------

# Steam tables of the model, breakpoints P = 50, 60, ..., 110 kPa.
_TABLE_P0, _TABLE_DP = 50.0, 10.0
_T_SAT = np.array([81.3167, 85.9258, 89.9315, 93.4854, 96.6870, 99.6059, 102.2923])  # °C
_LATENT = np.array([2305.42, 2293.64, 2283.30, 2274.05, 2265.65, 2257.92, 2250.76])  # kJ/kg

# Layout of the plant-parameter array and of the closed-loop state.
_PLANT_FIELDS = (
    "volume",
    "m_cw",
    "tau",
    "f_cw",
    "t_cw",
    "ua_a",
    "ua_b",
    "r_gas",
    "cp_water",
    "f_min",
    "f_max",
)
_VOL, _MCW, _TAU, _FCW, _TCW, _UAA, _UAB, _RGAS, _CP, _FMIN, _FMAX = range(len(_PLANT_FIELDS))
X_P, X_TW, X_FA, X_PM, X_PID = 0, 1, 2, 3, 4  # state indices; the PI state starts at X_PID
N_PLANT = X_PID  # plant states P, Tw, Fa, Pm (the DRL loop's whole state)
N_STATES = X_PID + STATE_SIZE
N_OBS = 5  # the DRL observation [Tw, Fa, Q, Pm, e]

OUTPUTS = ("P", "Pm", "Out4", "P_ref", "error", "u", "Fcw", "Fa", "Tw", "Q", "Fs_plant")


def plant_array(p: SCParams) -> NDArray[np.float64]:
    """The plant parameters of ``p`` as the float64 array the njit functions read."""
    return np.array([getattr(p, name) for name in _PLANT_FIELDS], dtype=np.float64)


def initial_state(p: SCParams) -> NDArray[np.float64]:
    """The closed-loop start ``[P, Tw, Fa, Pm, PI state]`` (the PI state 0; the DRL loop and
    the environment use the first :data:`N_PLANT` entries)."""
    x0 = np.zeros(N_STATES)
    x0[[X_P, X_TW, X_FA, X_PM]] = p.p0, p.t_w0, p.f_cw, p.p0
    return x0


def setpoint(p: SCParams, times: NDArray[np.float64]) -> NDArray[np.float64]:
    """``P_ref`` (kPa) at ``times`` (s): ``p_ref_initial``, then ``p_ref_final`` from
    ``p_ref_step_time`` on."""
    after = times >= p.p_ref_step_time - 1e-9 * p.horizon
    return np.where(after, p.p_ref_final, p.p_ref_initial)


@njit(cache=True, error_model="numpy")
def _table(values, p):
    """Linear interpolation/extrapolation of a steam table at pressure ``p`` (kPa)."""
    i = min(max(int(np.floor((p - _TABLE_P0) / _TABLE_DP)), 0), values.size - 2)
    w = (p - _TABLE_P0) / _TABLE_DP - i
    return values[i] + w * (values[i + 1] - values[i])


@njit(cache=True, error_model="numpy")
def _heat_flow(x, plant):
    """``(Q, Tc)``: heat removed by the cooling water (kW) and saturation temperature (°C)."""
    tc = _table(_T_SAT, x[X_P])
    d_in = max(tc - plant[_TCW], 1e-6)  # steam minus inlet water, K
    d_out = max(tc - x[X_TW], 1e-6)  # steam minus outlet water, K
    if abs(d_in - d_out) <= 1e-9 * d_in:
        dt_lm = 0.5 * (d_in + d_out)
    else:
        dt_lm = (d_in - d_out) / np.log(d_in / d_out)
    inv_ua = plant[_UAA] / max(x[X_FA], 1e-12) ** 0.8 + plant[_UAB]
    return dt_lm / inv_ua, tc


@njit(cache=True, error_model="numpy")
def cooling_command(u, plant):
    """The cooling-flow command ``clip(F_cw + u, f_min, f_max)`` (kg/s) for an offset ``u``."""
    return min(max(plant[_FCW] + u, plant[_FMIN]), plant[_FMAX])


@njit(cache=True, error_model="numpy")
def plant_rhs(x, fs, f_cmd, plant, dx):
    """Plant derivatives ``d[P, Tw, Fa, Pm]/dt`` into ``dx[:4]`` for steam flow ``fs`` and
    cooling-flow command ``f_cmd`` (kg/s); returns ``Q`` (kW) at state ``x``.

    The one plant model: the traditional loop (:func:`_rhs`), the DRL loop and the DRL
    environment all evaluate it.
    """
    q, tc = _heat_flow(x, plant)
    f_cond = q / _table(_LATENT, x[X_P])
    dx[X_P] = plant[_RGAS] / plant[_VOL] * (fs - f_cond) * tc
    dx[X_TW] = (q / plant[_CP] + x[X_FA] * (plant[_TCW] - x[X_TW])) / plant[_MCW]
    dx[X_FA] = (f_cmd - x[X_FA]) / plant[_TAU]
    dx[X_PM] = (x[X_P] - x[X_PM]) / (0.5 * plant[_TAU])
    return q


@njit(cache=True, error_model="numpy")
def _rhs(x, fs, p_ref, plant, pid, dx):
    """Closed-loop (plant + PI) derivatives into ``dx``; returns ``(u, Fcw, Q)`` at ``x``."""
    u = pid_law(x[X_PID:], pid, x[X_PM] - p_ref, dx[X_PID:])
    f_cmd = cooling_command(u, plant)
    return u, f_cmd, plant_rhs(x, fs, f_cmd, plant, dx)


@njit(cache=True, error_model="numpy")
def advance(x, fs, f_cmd, duration, substeps, plant, stages):
    """Integrate the plant state ``x`` (``[P, Tw, Fa, Pm]``, in place) over ``duration`` s
    under held ``fs`` and ``f_cmd`` (kg/s): ``substeps`` RK4 steps of :func:`plant_rhs`.

    ``stages`` is a ``(5, 4)`` scratch array. The DRL loop and the DRL environment
    (:mod:`stlfalsify.rl.envs.sc`) share it.
    """
    h = duration / substeps
    k1, k2, k3, k4, xs = stages[0], stages[1], stages[2], stages[3], stages[4]
    for _ in range(substeps):
        plant_rhs(x, fs, f_cmd, plant, k1)
        for i in range(N_PLANT):
            xs[i] = x[i] + 0.5 * h * k1[i]
        plant_rhs(xs, fs, f_cmd, plant, k2)
        for i in range(N_PLANT):
            xs[i] = x[i] + 0.5 * h * k2[i]
        plant_rhs(xs, fs, f_cmd, plant, k3)
        for i in range(N_PLANT):
            xs[i] = x[i] + h * k3[i]
        plant_rhs(xs, fs, f_cmd, plant, k4)
        for i in range(N_PLANT):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model="numpy")
def observe(x, p_ref, plant, obs):
    """The DRL observation ``[Tw (°C), Fa (kg/s), Q (kW), Pm (kPa), Pm - P_ref (kPa)]`` of
    plant state ``x`` into ``obs``; returns ``Q``."""
    q = _heat_flow(x, plant)[0]
    obs[0] = x[X_TW]
    obs[1] = x[X_FA]
    obs[2] = q
    obs[3] = x[X_PM]
    obs[4] = x[X_PM] - p_ref
    return q


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch(fs, p_ref, x0, plant, pid, dt, substeps, delay):
    """Outputs ``(len(OUTPUTS), B, n)`` for steam flows ``fs`` ``(B, n)`` on the grid."""
    batch, n = fs.shape
    out = np.empty((len(OUTPUTS), batch, n))
    h = dt / substeps
    for b in prange(batch):
        x = x0.copy()
        stages = np.empty((5, N_STATES))
        k1, k2, k3, k4, xs = stages[0], stages[1], stages[2], stages[3], stages[4]
        for k in range(n):
            f = fs[b, k - delay] if k >= delay else 0.0
            r = p_ref[k]
            u, f_cmd, q = _rhs(x, f, r, plant, pid, k1)
            out[0, b, k] = x[X_P]
            out[1, b, k] = x[X_PM]
            out[2, b, k] = x[X_PM]
            out[3, b, k] = r
            out[4, b, k] = x[X_PM] - r
            out[5, b, k] = u
            out[6, b, k] = f_cmd
            out[7, b, k] = x[X_FA]
            out[8, b, k] = x[X_TW]
            out[9, b, k] = q
            out[10, b, k] = f
            if k == n - 1:
                break
            for s in range(substeps):
                if s > 0:
                    _rhs(x, f, r, plant, pid, k1)
                for i in range(N_STATES):
                    xs[i] = x[i] + 0.5 * h * k1[i]
                _rhs(xs, f, r, plant, pid, k2)
                for i in range(N_STATES):
                    xs[i] = x[i] + 0.5 * h * k2[i]
                _rhs(xs, f, r, plant, pid, k3)
                for i in range(N_STATES):
                    xs[i] = x[i] + h * k3[i]
                _rhs(xs, f, r, plant, pid, k4)
                for i in range(N_STATES):
                    x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_batch_drl(fs, p_ref, x0, plant, net, u_lo, u_hi, every, dt, substeps, delay):
    """Outputs ``(len(OUTPUTS), B, n)`` for steam flows ``fs`` ``(B, n)`` under the agent
    ``net`` (an :class:`MLP`) acting every ``every`` grid steps; its action is limited to
    ``[u_lo, u_hi]`` and held with the command ``clip(F_cw + u)`` until the next sample."""
    batch, n = fs.shape
    out = np.empty((len(OUTPUTS), batch, n))
    for b in prange(batch):
        x = x0[:N_PLANT].copy()
        stages = np.empty((5, N_PLANT))
        work = np.empty(2 * net.dims.max())
        obs = np.empty(N_OBS)
        act = np.empty(net.low.size)
        u = f_cmd = 0.0
        for k in range(n):
            f = fs[b, k - delay] if k >= delay else 0.0
            r = p_ref[k]
            q = observe(x, r, plant, obs)
            if k % every == 0:
                mlp_act(net, obs, work, act)
                u = min(max(act[0], u_lo), u_hi)
                f_cmd = cooling_command(u, plant)
            out[0, b, k] = x[X_P]
            out[1, b, k] = x[X_PM]
            out[2, b, k] = x[X_PM]
            out[3, b, k] = r
            out[4, b, k] = x[X_PM] - r
            out[5, b, k] = u
            out[6, b, k] = f_cmd
            out[7, b, k] = x[X_FA]
            out[8, b, k] = x[X_TW]
            out[9, b, k] = q
            out[10, b, k] = f
            if k == n - 1:
                break
            advance(x, f, f_cmd, dt, substeps, plant, stages)
    return out


class SteamCondenser(GridSystem):
    """The ``sc-t`` closed loop. Input ``Fs`` (kg/s); outputs (on the grid):

    ``P``, ``Pm`` (kPa, condenser and measured pressure), ``Out4`` (= ``Pm``, the model's
    root outport read by the Breach spec), ``P_ref`` (kPa, set-point), ``error``
    (``Pm - P_ref``, kPa, signed), ``u`` (PI output, kg/s), ``Fcw`` (saturated cooling-flow
    command ``clip(F_cw + u)``, kg/s), ``Fa`` (actuated cooling flow, kg/s), ``Tw`` (°C),
    ``Q`` (kW) and ``Fs_plant`` (the steam flow the plant sees after ``input_delay``, kg/s).
    """

    def __init__(self, params: SCParams) -> None:
        p = params
        super().__init__(
            [InputSignal("Fs", p.fs_min, p.fs_max)], OUTPUTS, p.horizon, p.dt, name="sc-t"
        )
        self.params = p
        self._plant = plant_array(p)
        self._pid = p.pid().as_array()
        self._x0 = initial_state(p)
        self._p_ref = setpoint(p, self.times)
        self._delay = round(p.input_delay / p.dt)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        out = _simulate_batch(
            np.ascontiguousarray(u[:, :, 0]),
            self._p_ref,
            self._x0,
            self._plant,
            self._pid,
            self.params.dt,
            self.params.substeps,
            self._delay,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class SteamCondenserDRL(SteamCondenser):
    """The SC loop under a trained agent (``sc-ddpg``, ``sc-ppo``, ``sc-a2c``): every
    ``agent_ts`` the agent's action (kg/s, limited to ``[agent_u_min, agent_u_max]``) is the
    offset ``u`` on ``F_cw``; the outputs are those of :class:`SteamCondenser` (``u`` is the
    saturated action)."""

    def __init__(self, params: SCParams, agent_id: str) -> None:
        super().__init__(params)
        self.name = agent_id
        self.agent, self.agent_info = load_agent(agent_id)
        self._every = round(params.agent_ts / params.dt)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch_drl(
            np.ascontiguousarray(u[:, :, 0]),
            self._p_ref,
            self._x0,
            self._plant,
            self.agent,
            p.agent_u_min,
            p.agent_u_max,
            self._every,
            p.dt,
            p.substeps,
            self._delay,
        )
        return dict(zip(OUTPUTS, out, strict=True))


# -- registration -------------------------------------------------------------------------


def _benchmark(id: str, system: SteamCondenser, controller: str) -> Benchmark:
    """An SC entry: the RQ2 inputs and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(7)),
        spec_texts={
            "S1": "alw_[30,35] (abs(error[t]) <= 0.5)",
            "S1-rq2": "alw_[30,35] (Out4[t] >= 86.5 and Out4[t] <= 87.5)",
            "S1-rq1": "alw_[29.9,35] (abs(error[t]) <= 0.5)",
            "S2": "alw_[30,35] (abs(error[t]) == 0)",
            "S3": "ev_[30,35] alw_[0,4] (abs(error[t]) <= 0.4)",
        },
        description=(
            f"Steam condenser (Yi Cao) under {controller}; input: steam "
            "flow Fs in [3.99, 4.01] kg/s, 7 pieces of 5 s; set-point 90 -> 87 kPa at 2 s. "
            "S1: |Pm - P_ref| <= 0.5 on [30, 35]; S1-rq2 is the artifact's Breach band "
            "86.5 <= Out4 <= 87.5 (the RQ2 table), S1-rq1 the RQ1 script's window."
        ),
        params=system.params,
    )


def make_sc_t(**overrides: Any) -> Benchmark:
    """The ``sc-t`` entry; ``overrides`` replace fields of :class:`SCParams`."""
    p = replace_params(SCParams(), overrides, benchmark="sc-t")
    return _benchmark("sc-t", SteamCondenser(p), "a continuous PI pressure controller")


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`SCParams`, overridable)."""

    def build(p: SCParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            SteamCondenserDRL(p, agent_id),
            f"the {algo} agent (cooling-flow offset on F_cw every 0.1 s from "
            "[Tw, Fa, Q, Pm, Pm - P_ref])",
        )

    return params_factory(agent_id, SCParams, build)


register("sc-t", make_sc_t)
register_trained({a: _drl_factory(a) for a in ("sc-ddpg", "sc-ppo", "sc-a2c")})
