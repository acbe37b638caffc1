"""The WT (wind turbine) DRL environment of the reference card §6, on ``wt.advance``: the
torque agent of ``wt-ddpg`` / ``wt-ppo`` with the pitch PI and its 0.24 rad cap
(:func:`~stlfalsify.systems.wt.drl_params`).

* **Step** (``Ts = agent_ts`` = 0.1 s, one grid step of ``dt``): the action ``a`` is
  clipped to the box, mapped to the torque demand (kN m x 1000, see Action), held over the
  step, through the torque rate limiter (±15 000 N m/s, IC 0) and saturation (<= 47 402.91
  N m) to the generator; the pitch PI runs as in ``wt-t`` with its command capped at 0.24 rad.
  :func:`~stlfalsify.systems.wt.advance` integrates the step (the closed loop's own function).
* **Observation** (4,), float32, unbounded, no normalisation:
  ``[omega_g_f, theta^-, omega_g_f - omega_g_rated, theta^- - theta_d^-]``
  (:func:`~stlfalsify.systems.wt.observe`): filtered generator speed (rad/s), the filtered
  pitch and the rate-limited pitch command of the previous step (deg, unit delays, IC 0).
* **Action** (1,): generator torque in kN m, ``Box(21, 47.40291)`` (the card's
  ``rlNumericSpec``; the RL model's gain x1000 follows); ``normalize_action=True`` (PPO):
  ``Box(-1, 1)`` mapped affinely onto [21, 47.40291] kN m
  (:func:`~stlfalsify.systems.wt.action_map`, which the DRL loop applies by the agent's
  box). SB3's Gaussian policy starts with its mean near 0 and the environment clips the
  action to the box: on the card's box every early action would be 21 kN m, and the reward
  would not depend on the action at all.
* **Reward** (:func:`reward`) ``(Omega > 14.3 rpm ? -5 : 1) + (theta > 14.2 deg ? -5 : 1) -
  tanh(|omega_g_f - omega_g_rated| / 4.5)`` (rad/s), from the state after the action, at
  most 2 per step; no termination penalty (the card's reward has none).
* **Termination** ``t > 180 s and (theta > 15 deg or Omega > 15 rpm)``, ``t`` the time after
  the step, or a stall ``Omega < 5 rpm`` (:data:`STALL_OMEGA`, added: see below); episode
  ``horizon`` 630 s = 6300 steps, then truncation.
* **Reset**: no randomised state (the training script has no reset function): the
  parameter-file initial conditions of ``wt-t`` (``initial_state``). The training input is
  the wind of the RQ1 models: levels ``U[wind_low, wind_high]`` = U[8, 16] m/s redrawn every
  ``wind_period`` = 60 s (``change_freq``; new values at t = 0, 60, ..., 600), linearly
  interpolated inside a grid step like the closed loop's input. Reset option (for
  evaluation): ``wind``, the wind speed per grid step (m/s, a scalar or an array from t = 0,
  its last value held).

Deviations from MATLAB: the stall termination is added. A torque above the aerodynamic
torque (at 8 m/s that is about 25 kN m, within the box) decelerates the rotor, and as
``lambda -> 0`` the fitted ``cP / lambda`` diverges (``wt.py``'s guards, lambda >= 3 and
Omega >= 0, keep it finite: the rotor stays stopped); the card's termination only watches
over-speed, and a stalled episode teaches nothing, so it ends there (no penalty: losing the
remaining positive rewards is the penalty). The training model ``RL_WT_torque`` is not in
the artifact; its wind source is unknown, so the RQ1 models' random 60-s steps are used
(card §6), without the RQ1 Rate Transition's one-sample delay (the first 60 s are a random
level, not the 8 m/s IC). The RL models' solver ode1be is replaced by the RK4 of ``wt-t``
(card §10.5). The observation is float32 (gymnasium's Box; the environment integrates in
float64 and rounds only what it returns). MATLAB's actor ends in tanh then a trainable
affine layer (no scaling); SB3's actor ends in tanh rescaled to the box (DDPG) or a clipped
Gaussian mean (PPO), so the action never leaves ``[21, 47.40291]`` kN m. ``info["Mg"]`` is
the generator torque (N m) applied at the step's start.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.wt import (
    _DEG,
    _RPM,
    CP_COEFFS,
    CT_COEFFS,
    DRL_ACTION_GAIN,
    DRL_TORQUE_RANGE,
    N_STATES,
    X_OM,
    X_THF,
    X_WGF,
    WTParams,
    _param_array,
    action_map,
    advance,
    drl_params,
    initial_state,
    observe,
)

#: Action box (kN m): the card's ``rlNumericSpec`` [21, 47.40291].
ACTION_LOW, ACTION_HIGH = (t / DRL_ACTION_GAIN for t in DRL_TORQUE_RANGE)
#: Reward and termination thresholds: rotor speed (rpm) and filtered pitch (deg).
OMEGA_LIMIT, THETA_LIMIT = 14.3, 14.2
DONE_OMEGA, DONE_THETA, DONE_AFTER = 15.0, 15.0, 180.0  # rpm, deg, s (``time_tol``)
#: Rotor speed (rpm) below which the episode ends as a stall (not in the card, see above).
STALL_OMEGA = 5.0


def reward(omega_rpm: float, theta_deg: float, speed_error: float) -> float:
    """The card's reward for rotor speed ``omega_rpm`` (rpm), filtered pitch ``theta_deg``
    (deg) and generator speed error ``speed_error`` (rad/s, filtered minus rated)."""
    return (
        (-5.0 if omega_rpm > OMEGA_LIMIT else 1.0)
        + (-5.0 if theta_deg > THETA_LIMIT else 1.0)
        - float(np.tanh(abs(speed_error) / 4.5))
    )


class WindTurbineEnv(gym.Env):
    """The wind turbine under an agent's generator torque (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: WTParams | None = None,
        *,
        horizon: float = 630.0,
        wind_period: float = 60.0,
        wind_low: float = 8.0,
        wind_high: float = 16.0,
        normalize_action: bool = False,
    ) -> None:
        self.params = p = params or drl_params()
        self.ts = p.agent_ts  # s, the agent sample time
        self._every = round(p.agent_ts / p.dt)
        self.max_steps = round(horizon / self.ts)
        self._done_after = round(DONE_AFTER / self.ts)  # steps: t > 180 s
        self.wind_period, self.wind_low, self.wind_high = wind_period, wind_low, wind_high
        self._c = _param_array(p)
        self._x0, self._mem0 = initial_state(p)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
        low, high = (-1.0, 1.0) if normalize_action else (ACTION_LOW, ACTION_HIGH)
        self.action_space = gym.spaces.Box(
            np.float32(low), np.float32(high), shape=(1,), dtype=np.float32
        )
        # the closed loop's map from the box to the torque demand (N m), float32 bounds as in
        # the exported policy
        self._offset, self._gain = action_map(
            float(self.action_space.low[0]), float(self.action_space.high[0])
        )
        self._x, self._mem = self._x0.copy(), self._mem0.copy()
        self._stages = tuple(np.empty(N_STATES) for _ in range(5))
        self._obs = np.zeros(4)
        self._wind = np.zeros(1)
        self._theta_prev = self._theta_d_prev = 0.0
        self._k = 0

    def _speed(self, i: int) -> float:
        """Wind speed (m/s) at grid step ``i``."""
        return float(self._wind[min(i, self._wind.size - 1)])

    def _observation(self) -> NDArray[np.float32]:
        observe(self._x, self._theta_prev, self._theta_d_prev, self._c, self._obs)
        return self._obs.astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        p = self.params
        if "wind" in options:
            self._wind = np.atleast_1d(np.asarray(options["wind"], dtype=np.float64)).ravel()
        else:
            n = self.max_steps * self._every + 1  # grid samples of the episode
            every = max(round(self.wind_period / p.dt), 1)
            levels = self.np_random.uniform(self.wind_low, self.wind_high, (n - 1) // every + 1)
            self._wind = np.repeat(levels, every)[:n]
        self._x, self._mem = self._x0.copy(), self._mem0.copy()
        self._theta_prev = self._theta_d_prev = 0.0  # unit delays, IC Theta0 = 0
        self._k = 0
        return self._observation(), {}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        space = self.action_space
        a = float(np.clip(np.asarray(action).ravel()[0], space.low[0], space.high[0]))
        demand = self._offset + self._gain * a
        mg = 0.0
        for i in range(self._every):
            j = self._k * self._every + i
            v0 = self._speed(j)
            v1 = self._speed(j + 1) if p.interpolate_wind else v0
            rec = advance(
                self._x, self._mem, v0, v1, demand, False, self._c, CP_COEFFS, CT_COEFFS,
                p.dt, p.substeps, *self._stages,
            )  # fmt: skip
            if i == 0:
                self._theta_prev, self._theta_d_prev, mg = rec[0], rec[5], rec[3]
        self._k += 1
        x = self._x
        omega, theta = x[X_OM] * _RPM, x[X_THF] * _DEG
        r = reward(omega, theta, x[X_WGF] - p.omega_g_rated)
        over = self._k > self._done_after and (theta > DONE_THETA or omega > DONE_OMEGA)
        terminated = bool(over or omega < STALL_OMEGA)
        truncated = self._k >= self.max_steps
        return self._observation(), r, terminated, truncated, {"Mg": mg}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = WindTurbineEnv

_HALF_RANGE = 0.5 * (ACTION_HIGH - ACTION_LOW)  # kN m: SB3's noise is in [-1, 1] units

#: The paper's agents on this environment (card §6; PPO has no script or agent).
RECIPES: dict[str, Recipe] = {
    "wt-ddpg": Recipe(
        system="wt",
        algo="ddpg",
        steps=378_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.95,
            tau=5e-3,
            batch_size=256,
            buffer_size=1_000_000,
            learning_starts=1000,
            n_steps=40,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=[64, 32], qf=[64, 32])),
        noise=("ou", round(0.3 / _HALF_RANGE, 4)),
        note=(
            "card (RL_WT_DDPG_torque.m): actor 4-FC64-ReLU-FC32-ReLU-FC1-tanh-FC(1) (trainable "
            "affine output), critic obs FC64-ReLU-FC32 + action FC32, add, ReLU, FC1; lr 1e-4 / "
            "1e-3, gradient threshold 1, tau 1e-3, gamma 0.95, batch 256, n-step 40, buffer "
            "1e6, 5000 episodes of 6300 steps (31.5M steps); exploration MATLAB's default "
            "(OU sigma 0.3 kN m, mean attraction 0.15). Carried over: sizes (pi [64, 32], the "
            "tanh rescaled to the box instead of the affine layer; qf [64, 32] on [s, a]), "
            "ReLU, gamma, batch, n_steps 40, buffer, OU sigma 0.3 kN m = 0.0227 normalised "
            "(theta 0.15, dt 0.1). Dropped: gradient threshold. Not in the card: a stop "
            "value (window 20 only), so no stop_reward. Chosen: 378k steps (60 episodes, 1.2 % "
            "of MATLAB's budget), so lr 1e-3 (the critic's) for both and tau 5e-3; "
            "learning_starts 1000. 344 steps/s of CPU on one core measured (1500 training "
            "steps after a 3000-step CLI run's warm-up; the CLI run itself, on a loaded "
            "machine, 220), about 18 minutes."
        ),
    ),
    "wt-ppo": Recipe(
        system="wt",
        algo="ppo",
        steps=3_600_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.95,
            n_steps=512,
            batch_size=128,
            n_epochs=3,
            clip_range=0.2,
            gae_lambda=0.95,
            ent_coef=0.01,
            max_grad_norm=1.0,
            normalize_advantage=False,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=[64, 32], vf=[64, 32])),
        env_options=dict(normalize_action=True),
        note=(
            "no PPO script or agent in the artifact (card §6): assumed to share the DDPG "
            "script's set-up: the torque action box [21, 47.40291] kN m (continuous: SB3's "
            "Gaussian policy, the deterministic action its mean clipped to the box), actor and "
            "critic trunks 64-32 (pi [64, 32], vf [64, 32]), ReLU, gamma 0.95, gradient "
            "threshold 1 (max_grad_norm); the PPO-only options are MATLAB's rlPPOAgentOptions "
            "defaults (ExperienceHorizon 512 = n_steps, MiniBatchSize 128, NumEpoch 3, "
            "ClipFactor 0.2, EntropyLossWeight 0.01, GAEFactor 0.95, no advantage "
            "normalisation); lr 1e-3 (the DDPG script's critic rate, as for wt-ddpg). Chosen: "
            "normalize_action (Box(-1, 1) mapped onto the torque box: SB3's Gaussian mean "
            "starts near 0, and on the kN m box every action would clip to 21). 3.6M steps "
            "(571 episodes, 11 % of MATLAB's 5000): 3232 steps/s of CPU on one core measured "
            "(5120 steps; the 3072-step CLI runs on a loaded machine 1900-3000), about 19 "
            "minutes."
        ),
    ),
}
