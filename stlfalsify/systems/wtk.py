"""``wtk-t``: the single water tank of MathWorks' ``watertank`` under its discrete PI (WTK).

Plant. One state, the water height ``H`` (m), filled by the commanded inflow ``V`` (the
controller output, unbounded and possibly negative: no pump or valve limit) and drained
through an outlet (Torricelli)::

    dH/dt = b_over_area * V - a_over_area * sqrt(H),    H >= 0 (integrator lower limit)

Controller. Simulink's discrete PID block in parallel form at ``controller_ts``, Forward
Euler integrator, on the signed error ``h_error = h_ref - H``:
``V_k = kp e_k + z_k``, ``z_{k+1} = z_k + ki Ts e_k``, ``z_0 = 0``
(:func:`~stlfalsify.systems.controllers.pid.pid_step`; ``kd = 0``, the filter ``N = 100``
is inert, no output limit, no anti-windup). ``H(0) = 3`` m.

Input. The reference height ``h_ref`` (m), piecewise constant; the falsification range is
[0, 20] with 4 pieces of 6 s (Breach ``UniStep`` / S-TaLiRo ``pconst``, 4 control points).

Numerics and modelling choices (the reference card leaves these open):

* **RK4 with ``substeps`` steps per grid interval** (default 1, i.e. 0.1 s) and ``V`` held
  (zero-order hold) between controller samples; the solver "FixedStepAuto" is unrecorded.
  The lower limit of the integrator is kept by flooring ``H`` at 0 inside every stage
  (``sqrt(max(H, 0))``) and after every step; an upper limit does not exist.
* ``h_ref`` is held over each grid interval; the controller samples it at its own period.
* **Units.** The model states none; heights are in m as the training scripts' plots label
  them, ``V`` is in the model's inflow units (``b_over_area`` in m/s per unit of ``V``).
* The RQ1 random reference (U[10, 20] every 8 s) passes a Rate Transition; the card does not
  say whether that model runs multitasking (for SC it does, with a 5 s delay), so no delay is
  modelled here: ``h_ref`` reaches the controller as drawn.

Hybrids (``wtk-hs``, ``wtk-hr0.1``, ``wtk-hr1``, ``wtk-ha``, RQ3, card §7; registered when
both ``wtk-ddpg`` and ``wtk-td3`` ship): the two agents, not the PID, act every
``controller_ts`` on the same observation; the applied inflow is DDPG's when ``|h_error| >
0.1`` (``hs``, the falsification scripts' ``switch_error``), when a held ``N(0, 1)`` draw is
positive (``hr``: 0.1 s or 1 s; a fresh sequence per simulation, as the artifact redraws the
seed, derived from the input so that a simulation is reproducible), or the mean (``ha``).

Requirements. Three versions of S1 disagree and are kept apart: ``S1`` is the paper's
Table 2 (``|error| <= 0.2`` on [5, 6], [11, 12], [17, 18]); ``S1-rq2`` is the Breach script
verbatim (``|h_error| < 1`` on [5, 5.9], ..., [23, 23.9]), the spec behind the paper's RQ2
table; ``S1-rq2-st`` is the S-TaLiRo script, which reads the signed ``h_error`` (undershoot
only); ``S1-rq1`` is the RQ1 script (``|error| <= 0.5`` on its 4-s windows of 8-s pieces).
Table 2's closed windows contain the reference steps at t = 6, 12, 18 of the default 6-s
pieces, so ``S1`` reads the jump itself. ``S3`` (◇ over the union of the three windows,
then □_[0, 0.8]) is read literally: a disjunction over the windows. ``S2`` (``error == 0``)
is a metric: its robustness is minus the largest error in the windows. S4 and S5 are not
defined for WTK.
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
from stlfalsify.systems.controllers.pid import STATE_SIZE, PIDParams, pid_step
from stlfalsify.systems.registry import (
    Benchmark,
    BenchmarkFactory,
    params_factory,
    register,
    replace_params,
)


@dataclass(frozen=True)
class WTKParams:
    """Parameters of ``wtk-t`` (heights in m, time in s, inflow in the model's units)."""

    b_over_area: float = 0.25  # m/s per unit of V, inflow gain b/A
    a_over_area: float = 0.1  # m^0.5/s, outflow coefficient a/A
    h0: float = 3.0  # m, initial height
    kp: float = 4.2489  # 1/m, proportional gain P (V per m of error)
    ki: float = 0.53994  # 1/(m s), integral gain I
    kd: float = 0.0  # s/m, derivative gain D
    n_filter: float = 100.0  # 1/s, derivative filter coefficient N
    controller_ts: float = 0.1  # s, PID sample time (a multiple of dt)
    h_ref_min: float = 0.0  # m, reference range (falsification)
    h_ref_max: float = 20.0  # m
    horizon: float = 24.0  # s
    dt: float = 0.1  # s, grid and output sample period
    substeps: int = 1  # RK4 steps per grid interval

    def __post_init__(self) -> None:
        for f in fields(self):
            if not np.isfinite(getattr(self, f.name)):
                raise ValueError(f"wtk-t: {f.name} must be finite, got {getattr(self, f.name)}")
        for name in ("b_over_area", "a_over_area", "n_filter", "controller_ts"):
            if not getattr(self, name) > 0:
                raise ValueError(f"wtk-t: {name} must be positive, got {getattr(self, name)}")
        if self.h0 < 0 or self.h_ref_min > self.h_ref_max:
            raise ValueError("wtk-t: need h0 >= 0 and h_ref_min <= h_ref_max")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"wtk-t: substeps must be a positive int, got {self.substeps!r}")
        ratio = self.controller_ts / self.dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"wtk-t: controller_ts must be a multiple of dt, got {self.controller_ts}"
            )

    def pid(self) -> PIDParams:
        """The discrete PID (no limits, no anti-windup)."""
        return PIDParams(p=self.kp, i=self.ki, d=self.kd, n=self.n_filter)


@dataclass(frozen=True)
class WTKHybridParams(WTKParams):
    """Parameters of the hybrids (``wtk-hs``, ``wtk-hr0.1``, ``wtk-hr1``, ``wtk-ha``; card §7):
    those of :class:`WTKParams` (the PID is unused) and the switch: ``switch_threshold`` (m,
    ``switch_error``: DDPG acts when ``|h_error| > switch_threshold``; 0.1 in the falsification
    scripts, 1 in the RQ1 / RQ3 evaluation script), ``switch_seed`` and
    ``switch_per_simulation`` (the random rule draws a fresh switching sequence per simulation,
    as the artifact's ``InitFcn`` does, derived from ``switch_seed`` and the input;
    :func:`~stlfalsify.systems.controllers.hybrid.simulation_seeds`)."""

    switch_threshold: float = 0.1  # m, switch_error of the scenario rule (BR, ST)
    switch_seed: int = 0  # mixed with each simulation's input into its switch seed
    switch_per_simulation: bool = True  # the artifact redraws the seed per simulation

    def __post_init__(self) -> None:
        check_switch_seed(self.switch_seed, "wtk hybrid")
        super().__post_init__()


#: The agents of every WTK hybrid (card §7): controller A (DDPG) and controller B (TD3).
HYBRID_AGENTS = ("wtk-ddpg", "wtk-td3")


# -- plant --------------------------------------------------------------------------------


@njit(cache=True)
def _dh(h, v, b_over_area, a_over_area):
    """dH/dt (m/s) at height ``h`` under inflow ``v``."""
    return b_over_area * v - a_over_area * np.sqrt(max(h, 0.0))


@njit(cache=True)
def advance(h, v, duration, substeps, b_over_area, a_over_area):
    """Height (m) after ``duration`` s under the held inflow ``v``: ``substeps`` RK4 steps,
    floored at 0 in every stage and after every step (the integrator's lower limit).

    The closed loops and the DRL environment (:mod:`stlfalsify.rl.envs.wtk`) share it.
    """
    step = duration / substeps
    for _ in range(substeps):
        k1 = _dh(h, v, b_over_area, a_over_area)
        k2 = _dh(h + 0.5 * step * k1, v, b_over_area, a_over_area)
        k3 = _dh(h + 0.5 * step * k2, v, b_over_area, a_over_area)
        k4 = _dh(h + step * k3, v, b_over_area, a_over_area)
        h = max(h + step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), 0.0)
    return h


# -- closed loop --------------------------------------------------------------------------

OUTPUTS = ("h", "h_error", "error", "V")
#: Outputs of the hybrids: :data:`OUTPUTS` (``V`` the applied inflow) and ``controller``,
#: DDPG's weight in it (1: DDPG acted, 0: TD3, 0.5: the average).
HYBRID_OUTPUTS = (*OUTPUTS, "controller")


@njit(cache=True, parallel=True)
def _simulate_batch(h_ref, h0, b_a, a_a, pid, ts, every, dt, substeps):
    """Outputs ``(len(OUTPUTS), B, n)`` for references ``h_ref`` ``(B, n)`` on the grid."""
    batch, n = h_ref.shape
    out = np.empty((len(OUTPUTS), batch, n))
    for b in prange(batch):
        state = np.zeros(STATE_SIZE)
        h, v = h0, 0.0
        for k in range(n):
            e = h_ref[b, k] - h
            if k % every == 0:
                v = pid_step(state, pid, e, ts)
            out[0, b, k] = h
            out[1, b, k] = e
            out[2, b, k] = abs(e)
            out[3, b, k] = v
            if k == n - 1:
                break
            h = advance(h, v, dt, substeps, b_a, a_a)
    return out


@njit(cache=True, parallel=True)
def _simulate_batch_drl(h_ref, h0, b_a, a_a, net, ts, every, dt, substeps):
    """Outputs ``(len(OUTPUTS), B, n)`` under the agent ``net`` (an :class:`MLP`) acting every
    ``every`` grid steps on the card's observation ``[I, e, H]`` (``I`` the Forward-Euler
    integral of ``e``, output before its update)."""
    batch, n = h_ref.shape
    out = np.empty((len(OUTPUTS), batch, n))
    for b in prange(batch):
        work = np.empty(2 * net.dims.max())
        obs = np.empty(3)
        act = np.empty(1)
        h, v, integral = h0, 0.0, 0.0
        for k in range(n):
            e = h_ref[b, k] - h
            if k % every == 0:
                obs[0] = integral
                obs[1] = e
                obs[2] = h
                mlp_act(net, obs, work, act)
                v = act[0]
                integral += ts * e
            out[0, b, k] = h
            out[1, b, k] = e
            out[2, b, k] = abs(e)
            out[3, b, k] = v
            if k == n - 1:
                break
            h = advance(h, v, dt, substeps, b_a, a_a)
    return out


@njit(cache=True, parallel=True)
def _simulate_batch_hybrid(
    h_ref, h0, b_a, a_a, net_a: MLP, net_b: MLP, ts, every, dt, substeps, rule: SwitchRule, seeds
):
    """Outputs ``(len(HYBRID_OUTPUTS), B, n)`` under a hybrid of the agents ``net_a`` (A) and
    ``net_b`` (B), both acting every ``every`` grid steps on :func:`_simulate_batch_drl`'s
    observation ``[I, e, H]`` (one integrator, card §7: the same observation feeds both).
    The applied inflow is :func:`~stlfalsify.systems.controllers.hybrid.blend` of the two
    actions with A's weight :func:`~stlfalsify.systems.controllers.hybrid.switch_weight`
    under ``rule`` (the scenario rule reading ``|e|``), ``seeds`` (B,) the switch seeds."""
    batch, n = h_ref.shape
    out = np.empty((len(HYBRID_OUTPUTS), batch, n))
    for b in prange(batch):
        work = np.empty(2 * max(net_a.dims.max(), net_b.dims.max()))
        obs = np.empty(3)
        act = np.empty(1)
        h, v, w, integral = h0, 0.0, 0.0, 0.0
        for k in range(n):
            e = h_ref[b, k] - h
            if k % every == 0:
                obs[0] = integral
                obs[1] = e
                obs[2] = h
                mlp_act(net_a, obs, work, act)
                v_a = act[0]
                mlp_act(net_b, obs, work, act)
                w = switch_weight(rule, seeds[b], k, abs(e))
                v = blend(w, v_a, act[0])
                integral += ts * e
            out[0, b, k] = h
            out[1, b, k] = e
            out[2, b, k] = abs(e)
            out[3, b, k] = v
            out[4, b, k] = w
            if k == n - 1:
                break
            h = advance(h, v, dt, substeps, b_a, a_a)
    return out


class WaterTank(GridSystem):
    """The ``wtk-t`` closed loop. Input ``h_ref`` (m); outputs (on the grid):

    ``h`` (water height H, m), ``h_error`` (``h_ref - H``, m, signed), ``error``
    (``|h_error|``, m) and ``V`` (PID output = inflow command, held between samples).
    """

    def __init__(
        self, params: WTKParams, outputs: tuple[str, ...] = OUTPUTS, name: str = "wtk-t"
    ) -> None:
        p = params
        super().__init__(
            [InputSignal("h_ref", p.h_ref_min, p.h_ref_max)], outputs, p.horizon, p.dt, name=name
        )
        self.params = p
        self._pid = p.pid().as_array()
        self._every = round(p.controller_ts / p.dt)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch(
            np.ascontiguousarray(u[:, :, 0]),
            p.h0,
            p.b_over_area,
            p.a_over_area,
            self._pid,
            p.controller_ts,
            self._every,
            p.dt,
            p.substeps,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class WaterTankDRL(WaterTank):
    """The WTK loop under a trained agent (``wtk-ddpg``, ``wtk-td3``): the agent's action is
    the inflow ``V``, every ``controller_ts``; the outputs are those of :class:`WaterTank`."""

    def __init__(self, params: WTKParams, agent_id: str) -> None:
        super().__init__(params)
        self.name = agent_id
        self.agent, self.agent_info = load_agent(agent_id)

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch_drl(
            np.ascontiguousarray(u[:, :, 0]),
            p.h0,
            p.b_over_area,
            p.a_over_area,
            self.agent,
            p.controller_ts,
            self._every,
            p.dt,
            p.substeps,
        )
        return dict(zip(OUTPUTS, out, strict=True))


class WaterTankHybrid(WaterTank):
    """The WTK loop under a hybrid of its two agents (card §7; the PID is unused): DDPG
    (``wtk-ddpg``, controller A) and TD3 (``wtk-td3``, B) both act every ``controller_ts``;
    ``variant`` (a key of :data:`~stlfalsify.systems.controllers.hybrid.HYBRID_VARIANTS`)
    picks the applied inflow:

    * ``hs``: DDPG when ``|h_error| > switch_threshold`` (0.1 m), else TD3;
    * ``hr0.1`` / ``hr1``: DDPG when an ``N(0, 1)`` draw held for 0.1 s / 1 s is positive,
      a fresh sequence per simulation (``switch_per_simulation``);
    * ``ha``: the mean of the two inflows.

    Outputs :data:`HYBRID_OUTPUTS`.
    """

    def __init__(self, params: WTKHybridParams, variant: str) -> None:
        super().__init__(params, HYBRID_OUTPUTS, f"wtk-{variant}")
        self.variant = variant
        self.rule = switch_rule(variant, params.dt, params.switch_threshold, inclusive=False)
        self.agent_a, self.agent_a_info = load_agent(HYBRID_AGENTS[0])
        self.agent_b, self.agent_b_info = load_agent(HYBRID_AGENTS[1])

    def _simulate(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        p = self.params
        out = _simulate_batch_hybrid(
            np.ascontiguousarray(u[:, :, 0]),
            p.h0,
            p.b_over_area,
            p.a_over_area,
            self.agent_a,
            self.agent_b,
            p.controller_ts,
            self._every,
            p.dt,
            p.substeps,
            self.rule,
            simulation_seeds(u, p.switch_seed, p.switch_per_simulation),
        )
        return dict(zip(HYBRID_OUTPUTS, out, strict=True))


# -- registration -------------------------------------------------------------------------


def _windows(template: str, windows: tuple[tuple[float, float], ...], joiner: str) -> str:
    """``template`` (with ``{a}``, ``{b}``) instantiated on every window, joined."""
    return f" {joiner} ".join(template.format(a=a, b=b) for a, b in windows)


_TABLE2 = ((5, 6), (11, 12), (17, 18))  # I of the paper's Table 2
_SCRIPT = ((5, 5.9), (11, 11.9), (17, 17.9), (23, 23.9))  # Breach / S-TaLiRo scripts
_RQ1 = ((3.9, 7.9), (11.9, 15.9), (19.9, 23.9))  # RQ1 evaluation script (8 s pieces)


def _benchmark(id: str, system: WaterTank, description: str) -> Benchmark:
    """A WTK entry: the RQ2 inputs and the specs shared by every controller."""
    return Benchmark(
        id=id,
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(4)),
        spec_texts={
            "S1": _windows("alw_[{a},{b}] (error[t] <= 0.2)", _TABLE2, "and"),
            "S1-rq2": _windows("alw_[{a},{b}](abs(h_error[t]) < 1)", _SCRIPT, "and"),
            "S1-rq2-st": _windows("alw_[{a},{b}] (h_error[t] <= 1)", _SCRIPT, "and"),
            "S1-rq1": _windows("alw_[{a},{b}] (error[t] <= 0.5)", _RQ1, "and"),
            "S2": _windows("alw_[{a},{b}] (error[t] == 0)", _TABLE2, "and"),
            "S3": _windows("(ev_[{a},{b}] alw_[0,0.8] (error[t] <= 0.15))", _TABLE2, "or"),
        },
        description=description + _SPECS_TEXT,
        params=system.params,
    )


_INPUT_TEXT = "input: reference height h_ref in [0, 20] m, 4 pieces of 6 s. "
_SPECS_TEXT = (
    "S1: |h_ref - H| <= 0.2 on [5,6], [11,12], [17,18] (Table 2); S1-rq2 is the Breach "
    "script's |h_error| < 1 on four windows (the RQ2 table), S1-rq2-st the S-TaLiRo script's "
    "signed h_error <= 1, S1-rq1 the RQ1 script's |error| <= 0.5 on its three 4-s windows."
)


def make_wtk_t(**overrides: Any) -> Benchmark:
    """The ``wtk-t`` entry; ``overrides`` replace fields of :class:`WTKParams`."""
    p = replace_params(WTKParams(), overrides, benchmark="wtk-t")
    return _benchmark(
        "wtk-t",
        WaterTank(p),
        "Water tank (MathWorks watertank) under a discrete PI level controller; " + _INPUT_TEXT,
    )


def _drl_factory(agent_id: str) -> BenchmarkFactory:
    """The factory of the entry ``agent_id`` (the plant of :class:`WTKParams`, overridable)."""

    def build(p: WTKParams) -> Benchmark:
        algo = algorithm_name(agent_id)
        return _benchmark(
            agent_id,
            WaterTankDRL(p, agent_id),
            f"Water tank (MathWorks watertank) under the {algo} agent (inflow V in [-50, 50] "
            "every 0.1 s from [integral of e, e, H]); " + _INPUT_TEXT,
        )

    return params_factory(agent_id, WTKParams, build)


def _hybrid_factory(variant: str) -> BenchmarkFactory:
    """The factory of the hybrid ``wtk-<variant>`` (:class:`WTKHybridParams`, overridable)."""
    id = f"wtk-{variant}"

    def build(p: WTKHybridParams) -> Benchmark:
        rule = rule_description(
            variant,
            f"DDPG when |h_error| > {p.switch_threshold:g}, else TD3",
            "the mean of the two inflows",
            "",
        )
        return _benchmark(
            id,
            WaterTankHybrid(p, variant),
            f"Water tank (MathWorks watertank) under a hybrid of the DDPG and TD3 agents "
            f"({rule}); " + _INPUT_TEXT,
        )

    return params_factory(id, WTKHybridParams, build)


register("wtk-t", make_wtk_t)
register_trained({a: _drl_factory(a) for a in ("wtk-ddpg", "wtk-td3")})
register_trained({f"wtk-{v}": _hybrid_factory(v) for v in HYBRID_VARIANTS}, needs=HYBRID_AGENTS)
