"""The ACC (adaptive cruise control) DRL environment of the reference card §6, on the plant of
:mod:`stlfalsify.systems.acc` (``advance``, ``observe``, ``is_done``: the closed loops' code).

* **Observation** (5,), float32: ``[v_set, d_rel, v_ego, d_safe, v_rel]`` (m/s, m, m/s, m,
  m/s), the Mux order of the models (not the scripts' description string); unbounded, no
  normalisation (``featureInputLayer(..., 'Normalization', 'none')``).
* **Action** (1,): the ego acceleration command ``a_ego`` (m/s²) in ``[action_low,
  action_high]``, default the card's ``rlNumericSpec`` ``[-3, 2]``; it then passes the
  models' ``Saturation`` block ``[a_min, a_max] = [-3, 2]`` and is held over ``Ts = 0.1`` s
  (the agent block is direct feedthrough: ``a_k = pi(o_k)``). The TD3 script's actor ends
  in an unscaled tanh, so its action is ``(-1, 1)``: its recipe sets ``action_low = -1``,
  ``action_high = 1``.
* **Reward**, from the state after the action (the reward the agent block reads at the next
  sample). ``reward="r1"`` (default): the chart of the training model
  ``DRL/model/ACC_RL.slx`` that every training script runs (the card cannot tell which reward
  the shipped agents saw; R2 lives in the RQ2 models, which are not trained on),
  ``2 exp(-|v_err|/10) + r_neg - 0.1 |l/10| + M`` with ``d~ = d_safe + 1``,
  ``v_err = v_ego - min(v_set, v_lead)`` if ``d_rel <= d~`` else ``v_ego - v_set``,
  ``M = 1[v_err² < 0.25]``, ``r_neg = -100 tanh(d~ - d_rel)`` if ``d_rel < d~`` else 0, and
  ``l`` the block input ``last_output`` *as wired*: the previous sample's reward (a Memory
  block with IC 0 on the chart's own output, card §6.2), so the first step's ``l`` is the
  reward of the initial state. ``reward="r2"``: the RQ2 models' chart,
  ``exp(-(v_err/3)²) + r_d + r_v - 0.1 tanh(|a1 - a2|/1.5) - (a1/10)²`` with ``a1``, ``a2``
  the last two saturated actions (IC 0). No extra termination penalty (the charts have none).
* **Termination** (subsystem ``episode termination``): ``d_rel < 0`` or ``v_ego < 0`` or
  ``d_rel - d_safe < -10`` m, after the step. **Episode length** ``horizon`` / ``Ts``
  (truncation): 30 s (300 steps, TD3 / SAC); the DDPG recipe sets 20 s (200 steps).
* **Reset** (the training model's ``InitFcn`` and the scripts' reset functions):
  ``x0_lead = 60 + randi(40)`` m (61 ... 100), ``v0_lead = 20 + randi(15)`` m/s (21 ... 35),
  ``x0_ego = 10`` m, ``v0_ego = 25`` m/s, actual accelerations 0; ``v_set`` uniform on
  ``v_set_range`` (m/s), on its integers when ``v_set_integer`` (DDPG: ``25 + randi(10)``,
  26 ... 35) or continuous (TD3 / SAC: ``20 + 10 rand``, the default [20, 30)).
* **Lead input during training**: the model's ``a_lead`` block, a fresh U(-1, 1) m/s² every
  ``lead_period`` = 2 s, through the plant's 0.1-s lag (a numpy stream replaces MATLAB's
  block RNG).
* **Reset options** (evaluation): ``x0_lead`` (m), ``v0_lead``, ``v_set`` (m/s) fix those
  draws; ``u_lead`` gives the lead command per step (m/s², the last value held).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.acc import (
    V_LEAD,
    ACCParams,
    advance,
    is_done,
    observe,
    plant_matrices,
)

#: The reward variants (card §6.2): R1 of the training model, R2 of the RQ2 models.
REWARDS = ("r1", "r2")


class AdaptiveCruiseControlEnv(gym.Env):
    """The ego car under an agent's acceleration command (see the module docstring).

    ``params`` gives the plant (lags, ``x0_ego``, ``v0_ego``, ``t_gap``, ``d_default``, the
    ``Saturation`` bounds ``a_min`` / ``a_max``, the lead command range, ``dt`` = ``Ts``); its
    ``x0_lead``, ``v0_lead`` and ``v_set`` are drawn per episode instead, its MPC fields unused.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: ACCParams | None = None,
        *,
        horizon: float = 30.0,
        reward: str = "r1",
        action_low: float = -3.0,
        action_high: float = 2.0,
        v_set_range: tuple[float, float] = (20.0, 30.0),
        v_set_integer: bool = False,
        lead_period: float = 2.0,
    ) -> None:
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        self.params = params or ACCParams()
        self.ts = self.params.dt
        self.max_steps = round(horizon / self.ts)
        self.reward_kind = reward
        self.v_set_range, self.v_set_integer = v_set_range, v_set_integer
        self.lead_every = max(round(lead_period / self.ts), 1)
        self._a, self._b = plant_matrices(self.params)
        self.observation_space = gym.spaces.Box(
            low=-np.inf, high=np.inf, shape=(5,), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(
            low=np.float32(action_low), high=np.float32(action_high), shape=(1,), dtype=np.float32
        )
        self._x = np.zeros(7)
        self._x_next = np.zeros(7)
        self._obs = np.zeros(5)
        self._v_set = 30.0
        self._u_lead = np.zeros(1)
        self._k = 0
        self._last_reward = 0.0  # R1's l: the previous sample's reward
        self._last_actions = (0.0, 0.0)  # R2's a1, a2

    def _observation(self) -> NDArray[np.float32]:
        p = self.params
        observe(self._x, self._v_set, p.t_gap, p.d_default, self._obs)
        return self._obs.astype(np.float32)

    def _reward(self) -> float:
        """R1 or R2 (module docstring) at the current state and observation buffer (after
        :meth:`_observation`)."""
        v_set, d_rel, v_ego, d_safe, _ = self._obs
        v_lead = self._x[V_LEAD]
        if self.reward_kind == "r1":
            d_near = d_safe + 1.0
            v_err = v_ego - (min(v_set, v_lead) if d_rel <= d_near else v_set)
            r_neg = -100.0 * np.tanh(d_near - d_rel) if d_rel < d_near else 0.0
            bonus = 1.0 if v_err**2 < 0.25 else 0.0
            return float(
                2.0 * np.exp(-abs(v_err) / 10.0)
                + r_neg
                - 0.1 * abs(self._last_reward / 10.0)
                + bonus
            )
        a1, a2 = self._last_actions
        r_d = -np.tanh((d_safe + 0.25 - d_rel) / 5.0) if d_rel < d_safe + 0.25 else 0.0
        r_v = -np.tanh((v_ego - v_set) / 2.0) if v_ego > v_set else 0.0
        v_err = v_ego - (min(v_set, v_lead) if d_rel - d_safe < 0.5 else v_set)
        return float(
            np.exp(-((v_err / 3.0) ** 2))
            + r_d
            + r_v
            - 0.1 * np.tanh(abs(a1 - a2) / 1.5)
            - (a1 / 10.0) ** 2
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        p, rng = self.params, self.np_random
        x0_lead = float(options.get("x0_lead", 60 + rng.integers(1, 41)))
        v0_lead = float(options.get("v0_lead", 20 + rng.integers(1, 16)))
        low, high = self.v_set_range
        if "v_set" in options:
            self._v_set = float(options["v_set"])
        elif self.v_set_integer:
            self._v_set = float(rng.integers(round(low), round(high) + 1))
        else:
            self._v_set = float(rng.uniform(low, high))
        self._x[:] = [x0_lead, v0_lead, 0.0, 0.0, p.x0_ego, p.v0_ego, 0.0]
        if "u_lead" in options:
            self._u_lead = np.asarray(options["u_lead"], dtype=np.float64).ravel()
        else:
            levels = rng.uniform(p.u_lead_min, p.u_lead_max, self.max_steps // self.lead_every + 1)
            self._u_lead = np.repeat(levels, self.lead_every)[: self.max_steps]
        self._k = 0
        self._last_actions = (0.0, 0.0)
        obs = self._observation()
        self._last_reward = 0.0
        self._last_reward = self._reward()  # the chart's output at t = 0 feeds its Memory
        return obs, {}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        a = float(np.clip(action[0], self.action_space.low[0], self.action_space.high[0]))
        a = min(max(a, p.a_min), p.a_max)  # the Saturation block
        u = float(self._u_lead[min(self._k, self._u_lead.size - 1)])
        advance(self._x, self._x_next, self._a, self._b, u, a)
        self._x, self._x_next = self._x_next, self._x
        self._k += 1
        self._last_actions = (a, self._last_actions[0])
        obs = self._observation()
        reward = self._reward()
        self._last_reward = reward
        terminated = bool(is_done(self._x, p.t_gap, p.d_default))
        truncated = self._k >= self.max_steps
        return obs, reward, terminated, truncated, {}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = AdaptiveCruiseControlEnv

#: The TD3 agent's fixed observation scaling ``(o - offset) / scale`` of ``[v_set, d_rel,
#: v_ego, d_safe, v_rel]`` (``Recipe.obs_offset`` / ``obs_scale``; m/s, m, m/s, m, m/s):
#: about the centre and half-range of the training episodes (v_set 20-30, d_rel 0-110,
#: v_ego 0-35, d_safe = 10 + 1.4 v_ego, v_rel about +-10).
TD3_OBS_OFFSET = (25.0, 50.0, 25.0, 45.0, 0.0)
TD3_OBS_SCALE = (5.0, 30.0, 10.0, 15.0, 5.0)

#: The card's agents on this environment (§6.3).
RECIPES: dict[str, Recipe] = {
    "acc-ddpg": Recipe(
        system="acc",
        algo="ddpg",
        steps=120_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.99,
            tau=5e-3,
            batch_size=64,
            buffer_size=1_000_000,
            learning_starts=1000,
            n_steps=20,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[64, 128, 256, 64], qf=[64, 128, 256, 64]),
            weight_decay=1e-4,
        ),
        noise=("ou", 0.24),
        env_options=dict(horizon=20.0, v_set_range=(26.0, 35.0), v_set_integer=True),
        note=(
            "card: actor 5-FC64-FC128-FC256-FC64-FC1-tanh, scaled to (-3, 2); critic state "
            "FC64-FC128 + action FC128, added, FC256-FC64-FC1; lr 1e-4 / 1e-3, gradient "
            "threshold 1, L2 1e-4, tau 1e-3, buffer 1e6, batch 64, n-step 20, OU sigma 0.6 "
            "(decay 1e-5), discount not set (MATLAB default 0.99); T = 20 s, v_set = 25 + "
            "randi(10); up to 5000 episodes (1M steps). Here: SB3's tanh actor unscaled to the "
            "[-3, 2] box (the same map), critic on [obs, action] with the state path's widths "
            "64-128-256-64, weight decay 1e-4, n-step 20, OU sigma 0.6 / 2.5 = 0.24 of the "
            "normalised range at the agent's 0.1 s; 120k steps (an eighth), so one lr 1e-3 "
            "(the critic's) and tau 5e-3; no noise decay and no gradient clipping (no SB3 "
            "equivalent), 1000 random warm-up steps; reward R1. 120k steps = 600 episodes: "
            "measured 98 steps/s (CPU time of one process, torch 1 thread, 2-core VM at "
            "load 4-5), about 20 minutes."
        ),
    ),
    "acc-td3": Recipe(
        system="acc",
        algo="td3",
        steps=75_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.99,
            batch_size=64,
            buffer_size=1_000_000,
            learning_starts=1000,
            n_steps=20,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[400, 300], qf=[400, 300]),
            weight_decay=1e-5,
        ),
        noise=("normal", 0.1),
        env_options=dict(action_low=-1.0, action_high=1.0),
        obs_offset=TD3_OBS_OFFSET,
        obs_scale=TD3_OBS_SCALE,
        note=(
            "card: actor 5-FC400-FC300-FC1-tanh with no scaling, so a in (-1, 1) m/s²; two "
            "critics state FC400-FC300 + action FC300, added, FC1; Adam lr 1e-3 both, gradient "
            "threshold 1, L2 1e-5 / 2e-4, gamma 0.99, n-step 20; noise, buffer, batch, tau "
            "and update delays MATLAB defaults (not in the artifact); T = 30 s, v_set = 20 + "
            "10 rand. Here: the action box (-1, 1) (the script's actor range; the [-3, 2] "
            "saturation never binds), critics on [obs, action] with widths 400-300, lr 1e-3, "
            "weight decay 1e-5 for both (one optimiser setting), Gaussian exploration sigma "
            "0.1 of the normalised range, batch 64, buffer 1e6, SB3's tau 0.005, policy "
            "delay 2 and target smoothing 0.2 / 0.5 (MATLAB's default 0.2 / 0.5 in action "
            "units, here equal), n-step 20, no gradient clipping, 1000 random warm-up steps; "
            "reward R1; scaled observations (TD3_OBS_OFFSET / TD3_OBS_SCALE; MATLAB's are "
            "raw): on raw ones a 41k-step run's actor saturated at +1 m/s² from the first "
            "thousands of steps (d_rel near 100 m into 400 ReLU units) and never left it. 75k "
            "steps = 250 episodes (MATLAB: up to 1.5M): measured 64 steps/s (CPU time, as "
            "DDPG), about 20 minutes."
        ),
    ),
    "acc-sac": Recipe(
        system="acc",
        algo="sac",
        steps=140_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.99,
            batch_size=128,
            buffer_size=1_000_000,
            learning_starts=1000,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[128, 64], qf=[128, 64]),
            weight_decay=1e-5,
        ),
        note=(
            "card: actor trunk 5-FC128, mean branch FC64-FC1, std branch FC64-FC1-softplus; "
            "two critics state FC128-FC64 + action FC64, added, FC1; Adam lr 1e-3 both, "
            "gradient threshold 1, L2 1e-5 / 2e-4, gamma 0.99, buffer 1e6, batch 128, "
            "UseDeterministicExploitation false; T = 30 s, v_set = 20 + 10 rand. Here: SB3's "
            "actor 128-64 with the mean and log-std heads on a shared FC64 (SB3 has no "
            "separate branches), tanh-squashed to [-3, 2] as MATLAB's SAC; critics on [obs, "
            "action] with widths 128-64, lr 1e-3, weight decay 1e-5, SB3's automatic entropy "
            "(target -1, as MATLAB's default) and tau 0.005, no gradient clipping, 1000 random "
            "warm-up steps; reward R1. The closed loop runs the deterministic (mean) action, "
            "not MATLAB's sampled one. 140k steps = 467 episodes (MATLAB: up to 1.5M): "
            "measured 119 steps/s (CPU time, as DDPG), about 20 minutes."
        ),
    ),
}
