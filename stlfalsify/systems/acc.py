"""ACC: MathWorks' adaptive cruise control under its MPC (``acc-t``, RQ2-T) or a DRL agent.

Plant. An ego car follows a lead car on a straight road. Both cars are the MathWorks
example's longitudinal model, acceleration command -> ``1/(s (tau s + 1))`` -> velocity
(``tau = 0.5`` s); the lead car's command ``in_lead`` first passes the model's
``State-Space`` filter ``a_L' = (in_lead - a_L) / 0.1``. State
``X = [x_L, v_L, ã_L, a_L, x_E, v_E, ã_E]`` (m, m/s, m/s², m/s², m, m/s, m/s²)::

    x_L' = v_L     v_L' = ã_L     ã_L' = (a_L - ã_L) / tau     a_L' = (in_lead - a_L) / 0.1
    x_E' = v_E     v_E' = ã_E     ã_E' = (a_ego - ã_E) / tau

``X(0) = [x0_lead, v0_lead, 0, 0, x0_ego, v0_ego, 0]``; no velocity or position limit (a
car may reverse). The specs read ``d_rel = x_L - x_E`` and
``d_safe = d_default + t_gap * v_ego``.

Controller. The ``Adaptive Cruise Control System`` block (``mpcadaslib``) as a linear MPC
sampled at ``dt`` on the prediction model ``[d_rel, v_E, ã_E, v_L]`` (``d_rel' = v_L - v_E``,
the ego model ``EgoModel = tf(1, [0.5 1 0])``, the lead speed ``v_L = v_ego + v_rel``
measured and held over the horizon), outputs ``v_ego`` and the spacing
``d_rel - t_gap v_ego``, with the block's two modes (MathWorks' documented rule, decided on
the measurement at every sample):

* **speed control** (``d_rel >= d_safe``): track ``v_set``; the spacing row has zero weight;
* **spacing control** (``d_rel < d_safe``): track ``min(v_set, v_L)`` and drive the spacing
  back to ``d_default`` (``d_rel -> d_safe``) with weight ``spacing_weight``.

Both modes keep the block's constraints ``a_min <= a_ego <= a_max`` (hard, the toolbox's MV
default) and the safe distance ``d_rel - t_gap v_ego >= d_default`` at every prediction step
(an output bound, soft with ECR 1 and slack weight ``ecr_weight``, the toolbox's OV
defaults). Each mode is one :class:`~stlfalsify.systems.controllers.mpc.LinearMPC`; the
compiled loop switches between them and warm-starts every QP from the previous active set
(one memory: both modes have the same constraint rows). ``a_ego`` is held over each sample.

Modelling choices (the card leaves the block's internals open; docs/systems.md):

* **Exact plant.** The plant is LTI and its inputs are held over each ``dt`` (the input
  pieces and the MPC's zero-order hold fall on the grid), so it is discretised exactly
  (matrix exponential). Simulink's auto-selected fixed-step solver is unrecorded.
* **State feedback, no disturbance model.** The block measures ``v_ego``, ``d_rel`` and
  ``v_rel``. The ego's actual acceleration ``ã_E`` is not measured, but the block's ego model
  is the plant's, driven by its own moves, which in ``acc-t`` are the applied ones: the loop
  passes the plant's ``ã_E``. The toolbox's default Kalman filter with an output integrator
  on ``v_ego`` was tried and follows worse (``v_ego`` overshoots to 33.5 m/s, spacing
  violations 10x larger on RQ1 inputs): the model is exact and the lead's acceleration, the
  only unmodelled input, is not a step on an output.
* **Weights and horizons.** Output weight ``speed_weight`` on ``v_ego`` (the toolbox default
  1). The MV-rate weight comes from ``ControllerBehavior`` (the block's only tuning knob,
  0 aggressive ... 1 smooth) by our map ``rate_weight = 10 ** (2 controller_behavior - 2)``:
  0.01, 0.1 (the toolbox default) and 1 at 0, 0.5 and 1. MV weight 0; ``control_horizon``
  moves (the toolbox default 2).
* **MaxVelocity (50 m/s) is left out** of the QP: both references are at most
  ``v_set`` = 30 m/s, so the bound is never active (checked: identical traces with it), and
  its 30 rows cost a third of the simulation time.
* **RQ2 vs RQ1.** The defaults are the RQ2-T model (``ACC_T_breach.slx``): prediction
  horizon 30, ``ControllerBehavior`` 0, ``v0_lead = 40`` m/s, T = 50 s, 10 control points
  (5-s pieces). The RQ1 / RQ3 evaluation setting is one override away,
  ``make("acc-t", **RQ1_SETTINGS)``: the RL models' MPC copy (horizon 50, behaviour 0.5),
  ``v0_lead = 25`` m/s, T = 30 s and 15 control points (RQ1's fresh value every 2 s).

DRL loops (``acc-ddpg``, ``acc-td3``, ``acc-sac``, registered when their weights ship): the
RQ2 RL models, no MPC. The agent (:func:`~stlfalsify.systems.controllers.mlp.mlp_act`) acts
every ``dt`` on ``[v_set, d_rel, v_ego, d_safe, v_rel]`` (card §6.1, the Mux order), its
action is saturated to ``[a_min, a_max]`` and held; the loop stops at the card's ``isdone``
(the trace repeats its last sample from there; ``terminate=False`` for the evaluation models,
``RQ1_DRL_SETTINGS``). The plant step :func:`advance`, :func:`observe` and :func:`is_done`
are shared by both loops and the training environment (:mod:`stlfalsify.rl.envs.acc`).

Hybrids (``acc-hs``, ``acc-hr0.1``, ``acc-hr1``, ``acc-ha``, RQ3, card §7; registered when
``acc-ddpg`` ships): the MPC (the RQ3 models' copy, horizon 50 and behaviour 0.5) and the
DDPG agent both act every ``dt``; the applied command is the MPC's when ``d_rel - d_safe >
5`` m (``hs``), when a held ``N(0, 1)`` draw is positive (``hr``: 0.1 s or 1 s, the same
sequence in every simulation as with the artifact's seed 0) or the mean (``ha``). The MPC
keeps running on its own previous move (:mod:`~stlfalsify.systems.controllers.hybrid`).

Requirements. ``S1`` ... ``S5`` are the paper's Table 2 with I = [0, 50] (windows are cut
at the trace end, so they also read a 30-s RQ1 trace); ``S1-rq2`` is the Breach script's
string (``d_safe`` written out, hard-coding 1.4 s and 10 m), the spec behind the RQ2 table.
``S3``'s inner window [t, t + 40] is truncated at the horizon (the monitor's default).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import scipy.linalg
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
from stlfalsify.systems.controllers.mpc import LinearMPC, MPCData, mpc_step
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)

#: Overrides for the RQ1 / RQ3 evaluation setting (card §2.3, §5):
#: ``make("acc-t", **RQ1_SETTINGS)``.
RQ1_SETTINGS = {
    "v0_lead": 25.0,
    "horizon": 30.0,
    "control_points": 15,
    "mpc_horizon": 50,
    "controller_behavior": 0.5,
}


@dataclass(frozen=True)
class ACCParams:
    """Parameters of ``acc-t`` (m, s, m/s, m/s²); defaults = the RQ2-T model."""

    x0_lead: float = 70.0  # m, initial lead position
    v0_lead: float = 40.0  # m/s, initial lead speed (RQ1: 25)
    x0_ego: float = 10.0  # m, initial ego position
    v0_ego: float = 25.0  # m/s, initial ego speed
    v_set: float = 30.0  # m/s, driver-set speed
    t_gap: float = 1.4  # s, time gap of the safe distance
    d_default: float = 10.0  # m, standstill spacing of the safe distance
    tau: float = 0.5  # s, actuator lag of both cars (Transfer Fcn 1/(0.5 s + 1))
    tau_lead_input: float = 0.1  # s, lead input filter (State-Space A = -10, B = 10)
    a_min: float = -3.0  # m/s², MPC acceleration bounds (MinAcceleration / MaxAcceleration)
    a_max: float = 2.0  # m/s²
    mpc_horizon: int = 30  # samples, PredictionHorizon (RQ1 / RQ3: 50)
    control_horizon: int = 2  # moves (MATLAB's default ControlHorizon)
    controller_behavior: float = 0.0  # ControllerBehavior in [0, 1] (RQ1 / RQ3: 0.5)
    speed_weight: float = 1.0  # 1/(m/s), output weight on v_ego
    spacing_weight: float = 1.0  # 1/m, output weight on the spacing (spacing control only)
    ecr_weight: float = 1e5  # slack weight of the soft output bounds
    u_lead_min: float = -1.0  # m/s², lead command range (amin_lead, amax_lead)
    u_lead_max: float = 1.0  # m/s²
    control_points: int = 10  # pieces of the default piecewise-constant input (RQ1: 15)
    horizon: float = 50.0  # s, simulated time (RQ1: 30)
    dt: float = 0.1  # s, grid, MPC sample time and plant zero-order hold

    def __post_init__(self) -> None:
        for f in fields(self):
            if not np.isfinite(getattr(self, f.name)):
                raise ValueError(f"acc-t: {f.name} must be finite, got {getattr(self, f.name)}")
        positive = ("tau", "tau_lead_input", "t_gap", "speed_weight", "ecr_weight", "dt")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"acc-t: {name} must be positive, got {getattr(self, name)}")
        for name in ("mpc_horizon", "control_horizon", "control_points"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"acc-t: {name} must be a positive int, got {value!r}")
        if self.control_horizon > self.mpc_horizon:
            raise ValueError("acc-t: control_horizon must not exceed mpc_horizon")
        if not (self.a_min < 0 < self.a_max and self.u_lead_min <= self.u_lead_max):
            raise ValueError("acc-t: need a_min < 0 < a_max and u_lead_min <= u_lead_max")
        if not (0 <= self.controller_behavior <= 1 and self.spacing_weight >= 0):
            raise ValueError("acc-t: need 0 <= controller_behavior <= 1, spacing_weight >= 0")

    @property
    def rate_weight(self) -> float:
        """MV-rate weight (s²/m) of the MPC from ``controller_behavior`` (our map)."""
        return 10.0 ** (2.0 * self.controller_behavior - 2.0)


@dataclass(frozen=True)
class ACCDRLParams(ACCParams):
    """Parameters of the DRL loops (``acc-ddpg``, ``acc-td3``, ``acc-sac``): the plant, grid and
    input fields of :class:`ACCParams` (its MPC fields are unused; ``a_min`` / ``a_max`` are the
    RL models' ``Saturation`` block) and ``terminate``: stop at the card's ``isdone``, as the
    RQ2 RL models do (the RQ1 / RQ3 evaluation models never stop: ``RQ1_DRL_SETTINGS``)."""

    terminate: bool = True


@dataclass(frozen=True)
class ACCHybridParams(ACCParams):
    """Parameters of the hybrids (``acc-hs``, ``acc-hr0.1``, ``acc-hr1``, ``acc-ha``; card §7):
    the plant and inputs of :class:`ACCParams` (RQ2 falsification: T = 50 s, ``v0_lead = 40``),
    the MPC copy of the RQ3 models (horizon 50, ``ControllerBehavior`` 0.5), and the switch:
    ``switch_threshold`` (m, ``switch_distance``: the MPC acts when ``d_rel - d_safe`` exceeds
    it), ``switch_seed`` and ``switch_per_simulation`` (the random rule's seed, the same
    switching sequence in every simulation unless ``switch_per_simulation``;
    :func:`~stlfalsify.systems.controllers.hybrid.simulation_seeds`)."""

    mpc_horizon: int = 50
    controller_behavior: float = 0.5
    switch_threshold: float = 5.0  # m, switch_distance of the scenario rule
    switch_seed: int = 0  # the Random Number block's seed
    switch_per_simulation: bool = False  # the artifact's seed is fixed (card §7)

    def __post_init__(self) -> None:
        check_switch_seed(self.switch_seed, "acc hybrid")
        super().__post_init__()


#: Overrides for the RQ1 evaluation setting of a DRL entry (card §2.3, §6.1: the evaluation
#: model ANDs ``isdone`` with 0): ``make("acc-ddpg", **RQ1_DRL_SETTINGS)``.
RQ1_DRL_SETTINGS = {**RQ1_SETTINGS, "terminate": False}

#: The agent of every ACC hybrid (card §7: DDPG_9_22).
HYBRID_AGENT = "acc-ddpg"


# -- plant --------------------------------------------------------------------------------

X_LEAD, V_LEAD, A_LEAD, A_LEAD_CMD, X_EGO, V_EGO, A_EGO = range(7)


def plant_matrices(p: ACCParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(A, B)`` of the plant ``X(k+1) = A X(k) + B [in_lead, a_ego]`` over one ``dt`` (ZOH)."""
    a = np.zeros((7, 7))
    b = np.zeros((7, 2))
    a[X_LEAD, V_LEAD] = a[V_LEAD, A_LEAD] = a[X_EGO, V_EGO] = a[V_EGO, A_EGO] = 1.0
    a[A_LEAD, A_LEAD] = a[A_EGO, A_EGO] = -1.0 / p.tau
    a[A_LEAD, A_LEAD_CMD] = 1.0 / p.tau
    a[A_LEAD_CMD, A_LEAD_CMD] = -1.0 / p.tau_lead_input
    b[A_LEAD_CMD, 0] = 1.0 / p.tau_lead_input
    b[A_EGO, 1] = 1.0 / p.tau
    return _zoh(a, b, p.dt)


def _zoh(
    a: NDArray[np.float64], b: NDArray[np.float64], dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Zero-order-hold discretisation of ``x' = a x + b u`` over ``dt`` seconds."""
    n, m = b.shape
    e = scipy.linalg.expm(np.block([[a, b], [np.zeros((m, n + m))]]) * dt)
    return np.ascontiguousarray(e[:n, :n]), np.ascontiguousarray(e[:n, n:])


@njit(cache=True)
def advance(x, x_next, a_plant, b_plant, u_lead, a_ego):
    """Write into ``x_next`` (7,) the plant state one ``dt`` after ``x`` (7,) under the held
    lead command ``u_lead`` and ego command ``a_ego`` (m/s²): ``A x + B [u_lead, a_ego]``
    with the exact ZOH matrices of :func:`plant_matrices`.

    The MPC loop, the DRL loop and the DRL environment (:mod:`stlfalsify.rl.envs.acc`) share it.
    """
    for i in range(x.size):
        s = b_plant[i, 0] * u_lead + b_plant[i, 1] * a_ego
        for j in range(x.size):
            s += a_plant[i, j] * x[j]
        x_next[i] = s


@njit(cache=True)
def observe(x, v_set, t_gap, d_default, obs):
    """Write the DRL observation ``[v_set, d_rel, v_ego, d_safe, v_rel]`` (m/s, m, m/s, m,
    m/s; card §6.1, the Mux order) of the plant state ``x`` into ``obs`` (5,)."""
    obs[0] = v_set
    obs[1] = x[X_LEAD] - x[X_EGO]
    obs[2] = x[V_EGO]
    obs[3] = d_default + t_gap * x[V_EGO]
    obs[4] = x[V_LEAD] - x[V_EGO]


@njit(cache=True)
def is_done(x, t_gap, d_default):
    """The RL models' ``isdone`` (card §6.1) at the plant state ``x``: a collision
    (``d_rel < 0``), a reversing ego (``v_ego < 0``) or ``d_rel - d_safe < -10`` m."""
    d_rel = x[X_LEAD] - x[X_EGO]
    return d_rel < 0.0 or x[V_EGO] < 0.0 or d_rel - (d_default + t_gap * x[V_EGO]) < -10.0


# -- controller ---------------------------------------------------------------------------


def prediction_model(p: ACCParams) -> tuple[NDArray[np.float64], ...]:
    """``(A, B, C)`` of the MPC's model: state ``[d_rel, v_E, ã_E, v_L]``, MV ``a_ego``,
    outputs ``[v_ego, d_rel - t_gap v_ego]`` (the lead speed is constant over the horizon)."""
    a = np.zeros((4, 4))
    a[0, 3], a[0, 1], a[1, 2], a[2, 2] = 1.0, -1.0, 1.0, -1.0 / p.tau
    b = np.array([[0.0], [0.0], [1.0 / p.tau], [0.0]])
    ad, bd = _zoh(a, b, p.dt)
    c = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, -p.t_gap, 0.0, 0.0]])
    return ad, bd, c


def build_mpc(p: ACCParams, spacing_control: bool) -> LinearMPC:
    """The MPC of one mode: speed control (``False``) or spacing control (``True``)."""
    a, b, c = prediction_model(p)
    return LinearMPC(
        a,
        b,
        c,
        horizon=p.mpc_horizon,
        control_horizon=p.control_horizon,
        output_weights=[p.speed_weight, p.spacing_weight if spacing_control else 0.0],
        rate_weights=p.rate_weight,
        u_min=p.a_min,
        u_max=p.a_max,
        y_min=[-np.inf, p.d_default],
        ecr_weight=p.ecr_weight,
        measured=(),
    )


# -- closed loop --------------------------------------------------------------------------

OUTPUTS = (
    "d_rel",
    "d_safe",
    "v_ego",
    "v_lead",
    "v_rel",
    "a_ego",
    "a_ego_actual",
    "a_lead",
    "x_ego",
    "x_lead",
    "spacing_mode",
    "qp_status",
)
#: Outputs of the DRL loops: those of ``acc-t`` with ``qp_status`` (no QP) replaced by
#: ``isdone`` (1 where the card's termination condition holds).
DRL_OUTPUTS = (*OUTPUTS[:-1], "isdone")
#: Outputs of the hybrids: those of ``acc-t`` (``qp_status`` and ``spacing_mode`` the MPC's,
#: which runs at every sample) and ``controller``, the MPC's weight in the applied command
#: (1: the MPC acted, 0: the agent, 0.5: the average).
HYBRID_OUTPUTS = (*OUTPUTS, "controller")


@njit(cache=True)
def _record(out, b, k, x, a_cmd, t_gap, d_default, spacing_mode, last):
    """Write the outputs of trace ``b`` at sample ``k``: the signals of the plant state
    ``x``, the command ``a_cmd`` (m/s²), ``spacing_mode`` (bool) and the last output
    (``qp_status`` or ``isdone``) ``last``, in the order of :data:`OUTPUTS`."""
    out[0, b, k] = x[X_LEAD] - x[X_EGO]
    out[1, b, k] = d_default + t_gap * x[V_EGO]
    out[2, b, k] = x[V_EGO]
    out[3, b, k] = x[V_LEAD]
    out[4, b, k] = x[V_LEAD] - x[V_EGO]
    out[5, b, k] = a_cmd
    out[6, b, k] = x[A_EGO]
    out[7, b, k] = x[A_LEAD]
    out[8, b, k] = x[X_EGO]
    out[9, b, k] = x[X_LEAD]
    out[10, b, k] = 1.0 if spacing_mode else 0.0
    out[11, b, k] = last


@njit(cache=True)
def _mpc_act(x, speed: MPCData, spacing: MPCData, consts, xc, r, no_md, a_prev, memory):
    """One move of the MPC at the plant state ``x``: ``(a, status, spacing_mode)`` with ``a``
    (1,) the command (m/s²) and ``status`` the QP's.

    ``consts`` starts ``[v_set, t_gap, d_default]``; the mode is spacing control when the
    measured ``d_rel < d_safe``. ``a_prev`` (1,) is the MPC's previous move, ``memory`` its
    QP warm start (updated); ``xc`` (4,), ``r`` (p, 2) (column 1 the spacing reference) and
    ``no_md`` (p + 1, 0) are the caller's buffers.
    """
    v_set, t_gap, d_default = consts[0], consts[1], consts[2]
    d_rel = x[X_LEAD] - x[X_EGO]
    d_safe = d_default + t_gap * x[V_EGO]
    spacing_mode = d_rel < d_safe
    r[:, 0] = min(v_set, x[V_LEAD]) if spacing_mode else v_set
    xc[0], xc[1], xc[2], xc[3] = d_rel, x[V_EGO], x[A_EGO], x[V_LEAD]
    data = spacing if spacing_mode else speed
    a, status, _ = mpc_step(data, xc, r, no_md, a_prev, memory)
    return a, status, spacing_mode


@njit(cache=True)
def _drl_act(net: MLP, x, consts, obs, work, act):
    """The agent's command (m/s²) at the plant state ``x``: its action on the observation of
    :func:`observe` (written into ``obs``), through the RL models' ``Saturation`` block
    ``[a_min, a_max]``. ``consts = [v_set, t_gap, d_default, a_min, a_max]``."""
    observe(x, consts[0], consts[1], consts[2], obs)
    mlp_act(net, obs, work, act)
    return min(max(act[0], consts[3]), consts[4])


@njit(cache=True, parallel=True)
def _simulate_batch(u_lead, x0, a_plant, b_plant, speed: MPCData, spacing: MPCData, consts, p):
    """Outputs ``(len(OUTPUTS), B, n)`` for lead commands ``u_lead`` ``(B, n)`` on the grid.

    ``consts = [v_set, t_gap, d_default]``; ``p`` is the MPC horizon (both modes). The mode
    is spacing control when the measured ``d_rel < d_safe``, else speed control.
    """
    t_gap, d_default = consts[1], consts[2]
    batch, n = u_lead.shape
    nx = x0.size
    out = np.empty((len(OUTPUTS), batch, n))
    for b in prange(batch):
        x = x0.copy()
        x_next = np.empty(nx)
        xc = np.empty(4)
        r = np.empty((p, 2))
        r[:, 1] = d_default  # spacing reference (weighted in spacing control only)
        no_md = np.zeros((p + 1, 0))
        memory = np.zeros(speed.nz + 1, np.int64)
        a_cmd = np.zeros(1)  # u(k-1); the block starts from the nominal 0
        for k in range(n):
            a_cmd, status, spacing_mode = _mpc_act(
                x, speed, spacing, consts, xc, r, no_md, a_cmd, memory
            )
            _record(out, b, k, x, a_cmd[0], t_gap, d_default, spacing_mode, status)
            if k == n - 1:
                break
            advance(x, x_next, a_plant, b_plant, u_lead[b, k], a_cmd[0])
            x, x_next = x_next, x
    return out


@njit(cache=True, parallel=True)
def _simulate_batch_drl(u_lead, x0, a_plant, b_plant, net: MLP, consts, terminate):
    """Outputs ``(len(DRL_OUTPUTS), B, n)`` for lead commands ``u_lead`` ``(B, n)`` under the
    agent ``net``, which acts at every grid sample on the observation of :func:`observe`.

    ``consts = [v_set, t_gap, d_default, a_min, a_max]``; the action passes the RL models'
    ``Saturation`` block ``[a_min, a_max]`` and is held over the sample (the agent block is
    direct feedthrough). ``spacing_mode`` is the MPC's mode rule ``d_rel < d_safe``
    (informative: the agent has no modes). With ``terminate`` the loop stops at the first
    sample where :func:`is_done` holds, as the RQ2 RL models do, and every later sample
    repeats that one (so robustness reads the truncated trace).
    """
    t_gap, d_default = consts[1], consts[2]
    batch, n = u_lead.shape
    nx = x0.size
    n_out = len(DRL_OUTPUTS)
    out = np.empty((n_out, batch, n))
    for b in prange(batch):
        x = x0.copy()
        x_next = np.empty(nx)
        work = np.empty(2 * net.dims.max())
        obs = np.empty(5)
        act = np.empty(1)
        stopped = False
        for k in range(n):
            if stopped:
                for i in range(n_out):
                    out[i, b, k] = out[i, b, k - 1]
                continue
            a_cmd = _drl_act(net, x, consts, obs, work, act)
            done = is_done(x, t_gap, d_default)
            _record(out, b, k, x, a_cmd, t_gap, d_default, obs[1] < obs[3], 1.0 if done else 0.0)
            stopped = terminate and done
            if k == n - 1:
                break
            advance(x, x_next, a_plant, b_plant, u_lead[b, k], a_cmd)
            x, x_next = x_next, x
    return out


@njit(cache=True, parallel=True)
def _simulate_batch_hybrid(
    u_lead, x0, a_plant, b_plant, speed, spacing, consts, p, net, rule: SwitchRule, seeds
):
    """Outputs ``(len(HYBRID_OUTPUTS), B, n)`` for lead commands ``u_lead`` ``(B, n)`` under a
    hybrid of the MPC (controller A) and the agent ``net`` (B), both acting every sample.

    The MPC is :func:`_simulate_batch`'s (``consts = [v_set, t_gap, d_default, a_min,
    a_max]``, horizon ``p``), the agent :func:`_simulate_batch_drl`'s (saturated, no
    termination: the hybrid models AND ``isdone`` with 0). The applied command is
    :func:`~stlfalsify.systems.controllers.hybrid.blend` of the two with the MPC's weight
    :func:`~stlfalsify.systems.controllers.hybrid.switch_weight` under ``rule`` (the scenario
    rule reads ``d_rel - d_safe``), ``seeds`` (B,) the simulations' switch seeds. The MPC
    runs in the background: its rate penalty and warm start follow its *own* previous move
    (card §5: the block has no applied-MV input), while its state is measured from the plant.
    """
    t_gap, d_default = consts[1], consts[2]
    batch, n = u_lead.shape
    nx = x0.size
    out = np.empty((len(HYBRID_OUTPUTS), batch, n))
    for b in prange(batch):
        x = x0.copy()
        x_next = np.empty(nx)
        xc = np.empty(4)
        r = np.empty((p, 2))
        r[:, 1] = d_default
        no_md = np.zeros((p + 1, 0))
        memory = np.zeros(speed.nz + 1, np.int64)
        a_mpc = np.zeros(1)
        work = np.empty(2 * net.dims.max())
        obs = np.empty(5)
        act = np.empty(1)
        for k in range(n):
            a_mpc, status, spacing_mode = _mpc_act(
                x, speed, spacing, consts, xc, r, no_md, a_mpc, memory
            )
            a_drl = _drl_act(net, x, consts, obs, work, act)
            gap = x[X_LEAD] - x[X_EGO] - (d_default + t_gap * x[V_EGO])
            w = switch_weight(rule, seeds[b], k, gap)
            a_cmd = blend(w, a_mpc[0], a_drl)
            _record(out, b, k, x, a_cmd, t_gap, d_default, spacing_mode, status)
            out[len(OUTPUTS), b, k] = w
            if k == n - 1:
                break
            advance(x, x_next, a_plant, b_plant, u_lead[b, k], a_cmd)
            x, x_next = x_next, x
    return out


class _ACCLoop(GridSystem):
    """What the MPC and DRL loops share: the input ``in_lead``, the grid, the exact plant
    matrices and the initial state of :class:`ACCParams`."""

    def __init__(self, params: ACCParams, outputs: tuple[str, ...], name: str) -> None:
        p = params
        super().__init__(
            [InputSignal("in_lead", p.u_lead_min, p.u_lead_max)],
            outputs,
            p.horizon,
            p.dt,
            name=name,
        )
        self.params = p
        self._a, self._b = plant_matrices(p)
        self._x0 = np.array([p.x0_lead, p.v0_lead, 0.0, 0.0, p.x0_ego, p.v0_ego, 0.0])


class AdaptiveCruiseControl(_ACCLoop):
    """The ``acc-t`` closed loop. Input ``in_lead`` (m/s²); outputs (on the grid):

    ``d_rel`` (``x_lead - x_ego``, m), ``d_safe`` (``d_default + t_gap v_ego``, m),
    ``v_ego``, ``v_lead``, ``v_rel`` (``v_lead - v_ego``) (m/s), ``a_ego`` (the MPC's
    acceleration command, the block's output, held over each sample, m/s²),
    ``a_ego_actual`` / ``a_lead`` (the cars' actual accelerations after the 0.5-s lag,
    m/s²), ``x_ego``, ``x_lead`` (m), ``spacing_mode`` (1 = spacing control, 0 = speed
    control) and ``qp_status`` (the MPC's QP status, :mod:`~stlfalsify.systems.controllers.qp`
    codes; 1 = solved).
    """

    def __init__(self, params: ACCParams) -> None:
        super().__init__(params, OUTPUTS, "acc-t")
        self.speed_mpc, self.spacing_mpc = build_mpc(params, False), build_mpc(params, True)
        self._consts = np.array([params.v_set, params.t_gap, params.d_default])

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        out = _simulate_batch(
            np.ascontiguousarray(u[:, :, 0]),
            self._x0,
            self._a,
            self._b,
            self.speed_mpc.data,
            self.spacing_mpc.data,
            self._consts,
            self.params.mpc_horizon,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class AdaptiveCruiseControlDRL(_ACCLoop):
    """The ACC loop under a trained agent (``acc-ddpg``, ``acc-td3``, ``acc-sac``): the RQ2 RL
    models (``ACC_RL_breach.slx``), no MPC. Every ``dt`` the agent maps
    ``[v_set, d_rel, v_ego, d_safe, v_rel]`` to ``a_ego``, saturated to ``[a_min, a_max]``;
    with ``params.terminate`` the trace freezes at the card's ``isdone``. Outputs
    :data:`DRL_OUTPUTS`: those of :class:`AdaptiveCruiseControl` (``a_ego`` the saturated
    action), with ``isdone`` (0/1) instead of ``qp_status``.
    """

    def __init__(self, params: ACCDRLParams, agent_id: str) -> None:
        super().__init__(params, DRL_OUTPUTS, agent_id)
        self.agent, self.agent_info = load_agent(agent_id)
        p = params
        self._consts = np.array([p.v_set, p.t_gap, p.d_default, p.a_min, p.a_max])

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        out = _simulate_batch_drl(
            np.ascontiguousarray(u[:, :, 0]),
            self._x0,
            self._a,
            self._b,
            self.agent,
            self._consts,
            self.params.terminate,
        )
        return dict(zip(DRL_OUTPUTS, out, strict=True))


class AdaptiveCruiseControlHybrid(_ACCLoop):
    """The ACC loop under a hybrid (card §7): the MPC (:class:`AdaptiveCruiseControl`'s, with
    the RQ3 copy's settings) and the DDPG agent ``acc-ddpg`` (saturated to ``[a_min, a_max]``)
    both act every ``dt``; ``variant`` (a key of
    :data:`~stlfalsify.systems.controllers.hybrid.HYBRID_VARIANTS`) picks the applied command:

    * ``hs``: the MPC when ``d_rel - d_safe > switch_threshold`` (5 m), else the agent;
    * ``hr0.1`` / ``hr1``: the MPC when an ``N(0, 1)`` draw held for 0.1 s / 1 s is positive;
    * ``ha``: the mean of the two commands.

    Outputs :data:`HYBRID_OUTPUTS` (``a_ego`` the applied command).
    """

    def __init__(self, params: ACCHybridParams, variant: str) -> None:
        super().__init__(params, HYBRID_OUTPUTS, f"acc-{variant}")
        self.variant = variant
        self.rule = switch_rule(variant, params.dt, params.switch_threshold, inclusive=False)
        self.speed_mpc, self.spacing_mpc = build_mpc(params, False), build_mpc(params, True)
        self.agent, self.agent_info = load_agent(HYBRID_AGENT)
        p = params
        self._consts = np.array([p.v_set, p.t_gap, p.d_default, p.a_min, p.a_max])

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch_hybrid(
            np.ascontiguousarray(u[:, :, 0]),
            self._x0,
            self._a,
            self._b,
            self.speed_mpc.data,
            self.spacing_mpc.data,
            self._consts,
            p.mpc_horizon,
            self.agent,
            self.rule,
            simulation_seeds(u, p.switch_seed, p.switch_per_simulation),
        )
        return dict(zip(HYBRID_OUTPUTS, out, strict=True))


# -- registration -------------------------------------------------------------------------


def _specs(p: ACCParams) -> dict[str, str]:
    phi3 = "d_rel[t] >= d_safe[t] + 0.2"
    return {
        "S1": "alw_[0,50] (d_rel[t] >= d_safe[t])",
        "S1-rq2": "alw_[0,50](d_rel[t] - 1.4 * v_ego[t] >= 10)",
        "S2": f"alw_[0,50] (v_ego[t] <= {p.v_set:g})",
        "S3": f"ev_[0,50] alw_[0,40] ({phi3})",
        "S4": f"alw_[0,50] ((not ({phi3})) => ev_[0,1] ({phi3}))",
        "S5": "ev_[0,50] (v_ego[t] >= 1)",
    }


def _benchmark(id: str, system: _ACCLoop, controller: str, settings: str) -> Benchmark:
    """An ACC entry: the RQ2 inputs and the specs shared by every controller; ``settings``
    names the overrides of the RQ1 evaluation setting."""
    p = system.params
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(p.control_points)),
        spec_texts=_specs(p),
        description=(
            f"Adaptive cruise control (MathWorks example) under {controller}; input: lead-car "
            "acceleration command in_lead in [-1, 1] m/s², 10 pieces of 5 s (RQ2). S1: "
            "d_rel >= d_safe = 10 + 1.4 v_ego on [0, 50]; S1-rq2 is the Breach string; "
            f"{settings} give the RQ1 evaluation setting."
        ),
        params=p,
    )


def make_acc_t(**overrides: Any) -> Benchmark:
    """The ``acc-t`` entry; ``overrides`` replace fields of :class:`ACCParams`."""
    p = replace_params(ACCParams(), overrides, benchmark="acc-t")
    return _benchmark(
        "acc-t", AdaptiveCruiseControl(p), "its MPC with speed / spacing modes", "RQ1_SETTINGS"
    )


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`ACCDRLParams`,
    overridable)."""

    def build(p: ACCDRLParams) -> Benchmark:
        system = AdaptiveCruiseControlDRL(p, agent_id)
        low, high = system.agent.low[0], system.agent.high[0]
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            system,
            f"the {algo} agent (a_ego in [{low:g}, {high:g}] m/s² every 0.1 s from [v_set, "
            f"d_rel, v_ego, d_safe, v_rel], {'' if p.terminate else 'not '}stopping at isdone)",
            "RQ1_DRL_SETTINGS",
        )

    return params_factory(agent_id, ACCDRLParams, build)


def _hybrid_factory(variant: str) -> BenchmarkFactory:
    """The factory of the hybrid ``acc-<variant>`` (:class:`ACCHybridParams`, overridable)."""
    id = f"acc-{variant}"

    def build(p: ACCHybridParams) -> Benchmark:
        rule = rule_description(
            variant,
            f"the MPC when d_rel - d_safe > {p.switch_threshold:g} m, else DDPG",
            "the mean of the MPC's and DDPG's commands",
            "the MPC or DDPG",
        )
        return _benchmark(
            id,
            AdaptiveCruiseControlHybrid(p, variant),
            f"a hybrid of its MPC and the DDPG agent ({rule})",
            "RQ1_SETTINGS",
        )

    return params_factory(id, ACCHybridParams, build)


register("acc-t", make_acc_t)
register_trained({a: _drl_factory(a) for a in ("acc-ddpg", "acc-td3", "acc-sac")})
register_trained({f"acc-{v}": _hybrid_factory(v) for v in HYBRID_VARIANTS}, needs=[HYBRID_AGENT])
