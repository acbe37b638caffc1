"""The APV (automatic parking valet) DRL environment of the reference card §6, on the closed
loop's own functions: the plant :func:`~stlfalsify.systems.apv_planner.arc_step`, the
saturation :func:`~stlfalsify.systems.apv.saturate`, the observation
:func:`~stlfalsify.systems.apv.observe` and the cached planner
:func:`~stlfalsify.systems.apv.plan_states` (those of ``apv-t``, ``apv-ddpg`` and ``apv-td3``).

* **Step** (``ts = dt`` = 0.1 s): the action ``[v, delta]`` passes the plant block's
  saturation (+-6.5 m/s, +-pi/4 rad: inert inside the action box) and the kinematic bicycle
  runs 0.1 s (the exact arc for held inputs).
* **Observation** (5,), float32, unbounded, no normalisation: the signed errors ``x_ref - x,
  y_ref - y, theta_ref - theta`` (m, m, rad) to the first preview row (the plan at ``min(t +
  0.1, 10)``) and the previous action ``v, delta`` (0 at reset, the Delays' IC).
* **Action**: ``Box([-6, -0.785], [6, 0.785])`` (``max_vel``, ``max_steer``: the card's tanh
  actor scaled by ``[6; 0.785]``).
* **Reward** (card §6.2, :func:`reward`), after the action: ``p_x + p_y + p_theta - tanh(e_x)
  - tanh(p_y) - tanh(p_theta) - 0.01 |v| - 0.1 |delta|`` with ``p_i = 2 exp(-1.5 e_i)``, the
  absolute errors ``e_i`` and the action just taken (the Memory on the agent's action). The
  chart's bug (tanh of the positive terms ``p_y``, ``p_theta`` instead of ``e_y``,
  ``e_theta``) is kept: it is the reward the paper's agents were trained on.
* **Termination** on the *signed* errors after the action (no Abs in the model):
  ``x_ref - x > 3`` or ``y_ref - y > 3`` or ``theta_ref - theta > 2`` (``isdone`` wired
  directly in the training model); ``terminate=False`` gives the RQ1 model's gated,
  never-terminating version. No termination penalty. Episode ``horizon`` 12 s = 120 steps,
  then truncation.
* **Reset**: the card's deterministic start ``(4, 12, 0)`` (``nominal_start``; the script's
  reset function is an unused copy from LKA) with its plan; ``random_start=True`` draws
  ``(xpos, ypos)`` from the RQ2 box ``[3, 5] x [11, 13]`` instead (re-planned, cached). Reset
  options (for evaluation): ``xpos``, ``ypos`` (m). ``info["start"]`` is the start used.

Deviations from MATLAB: the plan is the package's SCP planner (:mod:`stlfalsify.systems.apv`),
not fmincon's, so the reference differs from MATLAB's (as for ``apv-t``); the NLMPC tracker
that runs unused beside the agent in the training model is not simulated. The observation
is float32 (gymnasium's Box); the environment integrates in float64.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.apv import N_OBS, APVParams, observe, plan_states, saturate
from stlfalsify.systems.apv_planner import arc_step

#: The actor's action bounds ``[v, delta]`` (m/s, rad): ``max_vel``, ``max_steer``.
ACTION_HIGH = (6.0, 0.785)

#: The recipes' observation scale ``o / OBS_SCALE`` (m, m, rad, m/s, rad): the termination
#: limits for the errors (3 m, 3 m, 2 rad) and the action bounds for the previous action, so
#: that every input of the actor lies in about [-1, 1] (MATLAB's observations are raw).
OBS_SCALE = (3.0, 3.0, 2.0, 6.0, 0.785)


def reward(errors: NDArray[np.float64], action: NDArray[np.float64]) -> float:
    """The card's reward (chart bug kept) for the absolute pose errors ``errors`` =
    ``(e_x, e_y, e_theta)`` (m, m, rad) and the action just taken ``[v, delta]``."""
    px, py, pth = (2.0 * np.exp(-1.5 * float(e)) for e in errors)
    neg = -np.tanh(float(errors[0])) - np.tanh(py) - np.tanh(pth)
    return float(px + py + pth + neg - 0.01 * abs(action[0]) - 0.1 * abs(action[1]))


class ParkingValetEnv(gym.Env):
    """The ego car under an agent's speed and steering, tracking the plan (see the module
    docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: APVParams | None = None,
        *,
        horizon: float = 12.0,
        random_start: bool = False,
        terminate: bool = True,
    ) -> None:
        self.params = p = params or APVParams()
        self.ts = p.dt  # s, the agent sample time
        self.max_steps = round(horizon / self.ts)
        self.random_start, self.terminate = random_start, terminate
        self._u_max = p.u_max()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(N_OBS,), dtype=np.float32)
        high = np.array(ACTION_HIGH, dtype=np.float32)
        self.action_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self._pose = np.zeros(3)
        self._act = np.zeros(2)
        self._obs = np.zeros(N_OBS)
        self._plan = np.zeros((1, 3))
        self._k = 0

    def _reference(self) -> NDArray[np.float64]:
        """The first preview row: the plan at ``min(k + 1, N)``."""
        return self._plan[min(self._k + 1, self._plan.shape[0] - 1)]

    def _observation(self) -> NDArray[np.float32]:
        observe(self._pose, self._reference(), self._act, self._obs)
        return self._obs.astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        p = self.params
        x0, y0 = p.nominal_start
        if self.random_start:
            x0 = float(self.np_random.uniform(p.xpos_min, p.xpos_max))
            y0 = float(self.np_random.uniform(p.ypos_min, p.ypos_max))
        x0, y0 = float(options.get("xpos", x0)), float(options.get("ypos", y0))
        self._plan = plan_states(p, x0, y0)
        self._pose = np.array([x0, y0, 0.0])
        self._act = np.zeros(2)
        self._k = 0
        return self._observation(), {"start": (x0, y0)}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        high = np.array(ACTION_HIGH)
        self._act = np.clip(np.asarray(action, dtype=np.float64).ravel(), -high, high)
        v, delta = saturate(self._act, self._u_max)
        self._pose = np.array(arc_step(*self._pose, v, delta, p.dt, p.wheelbase))
        self._k += 1
        obs = self._observation()
        signed = self._obs[:3]
        terminated = self.terminate and bool(signed[0] > 3.0 or signed[1] > 3.0 or signed[2] > 2.0)
        truncated = self._k >= self.max_steps
        return obs, reward(np.abs(signed), self._act), terminated, truncated, {}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = ParkingValetEnv

_DDPG_CARD = (
    "card (DDPG script): actor 5-FC64-FC128-FC256-FC64-FC2-tanh-(x[6; 0.785]), critic "
    "s-FC64-FC128 (+ a-FC128), add, FC256, FC64, FC1, ReLU; lr 1e-4 / 1e-3, grad-clip 1, L2 "
    "1e-4, tau 1e-3, buffer 1e6, n-step 20, batch 128, OU sigma [0.6 m/s; 0.1 rad] (decay "
    "1e-5), gamma MW default 0.99, 5000 episodes of <= 120 steps from the fixed start (4, 12)."
)

#: The paper's agents on this environment (card §6; no TD3 script exists).
RECIPES: dict[str, Recipe] = {
    "apv-ddpg": Recipe(
        system="apv",
        algo="ddpg",
        steps=150_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.99,
            tau=5e-3,
            batch_size=128,
            buffer_size=1_000_000,
            learning_starts=20_000,
            n_steps=20,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[64, 128, 256, 64], qf=[64, 128, 256, 64]),
            weight_decay=1e-4,
        ),
        noise=("ou", 0.2),
        obs_scale=OBS_SCALE,
        env_options=dict(terminate=False),
        flush_denormal=True,
        switch_env=(50_000, {"terminate": True}),
        note=(
            _DDPG_CARD + " Carried over: sizes (qf [64, 128, 256, 64]: the state path, then the "
            "joint FC256-FC64), ReLU, L2 1e-4 (weight_decay), gamma, buffer, batch, n_steps 20, "
            "OU at dt 0.1 s with SB3's theta 0.15 (MATLAB's default mean attraction). Dropped: "
            "grad-clip, noise decay. Changed, run by run (docs/controllers.md, APV): the card's "
            "lr 1e-4, tau 1e-3, raw observations and OU sigma 0.1 made no progress in 32.7k "
            "steps (5450 episodes, each ended after 6 steps: the plan leaves the car behind; "
            "the card's 5000 episodes would have been spent there); lr 1e-3 (the critic's), "
            "tau 5e-3 and scaled observations (OBS_SCALE), as for afc-ddpg, and then also "
            "learning_starts 20000 (uniformly random actions first) and OU sigma 0.2, found "
            "the reward's early-exit optimum (episodes of 3 steps: the card's reward is "
            "negative once the errors grow and there is no termination penalty, so ending "
            "early pays); so the training runs the RQ1 model's dynamics, without early "
            "termination (terminate=False), which learned to track x and theta but let the y "
            "error grow (the chart's reward has no -tanh(e_y) term); so the card's early "
            "termination is switched on at 50k steps (switch_env, a curriculum). "
            "flush_denormal: 4-5x faster (Recipe). 150k steps (about 5900 episodes; MATLAB's "
            "5000 are at most 600k steps) at about 165 steps/s, about 16 minutes."
        ),
    ),
    "apv-td3": Recipe(
        system="apv",
        algo="td3",
        steps=180_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.99,
            tau=5e-3,
            batch_size=128,
            buffer_size=1_000_000,
            learning_starts=20_000,
            n_steps=20,
            policy_delay=2,
            target_policy_noise=0.2,
            target_noise_clip=0.5,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[64, 128, 256, 64], qf=[64, 128, 256, 64]),
            weight_decay=1e-4,
        ),
        noise=("normal", 0.2),
        obs_scale=OBS_SCALE,
        env_options=dict(terminate=False),
        flush_denormal=True,
        switch_env=(60_000, {"terminate": True}),
        note=(
            "No TD3 script ships (only the agent APV_TD3_Agent_9_27): the TD3 setup is "
            "unknown. " + _DDPG_CARD + " Chosen: apv-ddpg's recipe (two critics of its "
            "shape, lr 1e-3, scaled observations, learning_starts 20000, no early "
            "termination, then the card's termination from 60k steps, flush_denormal; why in "
            "its note) and, for the TD3-specific "
            "options, SB3's defaults (the TD3 paper's: tau 5e-3, policy_delay 2, target "
            "smoothing 0.2 clipped at 0.5, normalised), with Gaussian exploration 0.2 "
            "normalised. 180k steps (about 5450 episodes) at about 95 steps/s on the loaded "
            "machine, 33 minutes."
        ),
    ),
}
