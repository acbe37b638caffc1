"""The WTK (water tank) DRL environment of the reference card §6, on ``wtk.advance``.

* **Observation** (3,), float32: ``[∫e, e, H]`` with ``e = h_ref - H`` (m, signed) and the
  Forward-Euler integral ``I_{k+1} = I_k + Ts e_k`` (output ``I_k``, m·s); bounds
  ``[-inf, -inf, 0]`` to ``inf``; no normalisation.
* **Action** (1,): the inflow ``V`` applied to the tank. The card's action is unbounded; a
  tanh-squashed SB3 actor needs a box, so ``V`` is limited to ``[-action_max, action_max]``
  (default 50: a 17 m reference step, the largest of the RQ1 draws from ``H(0) = 3``, is
  then crossed in about 1.5 s; the traditional PI commands about 72 at that step).
* **Reward** ``10·1[|e| < 0.1] - 1[|e| >= 0.1] - 100·isdone``, from the state after the
  action; **termination** ``H <= 0`` or ``H >= 20``; episode ``horizon`` = 30 s at
  ``Ts = 0.1`` (300 steps, then truncation).
* **Reset**: ``H(0) ~ N(10, 3²)`` redrawn until ``0 < H(0) < 20``; ``I = 0``. Reset options
  (for evaluation): ``h0`` fixes ``H(0)`` (m, in (0, 20)), ``reference`` gives ``h_ref`` per
  step (m, the last value held).
* **Reference**: the artifact's training model draws ``h_ref ~ U[10, 20]`` every 4 s (the
  training script's reference lines are commented out, so which one the paper's agents saw is
  unknown, card §2); that is the default here (``reference_period`` = 4,
  ``reference_low``/``high`` = 10/20); ``reference_period=None`` holds ``h_ref = 10``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.wtk import WTKParams, advance


class WaterTankEnv(gym.Env):
    """The water tank under an agent's inflow command (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: WTKParams | None = None,
        *,
        horizon: float = 30.0,
        action_max: float = 50.0,
        reference_period: float | None = 4.0,
        reference_low: float = 10.0,
        reference_high: float = 20.0,
    ) -> None:
        self.params = params or WTKParams()
        self.ts = self.params.controller_ts
        self.max_steps = round(horizon / self.ts)
        self.reference_period = reference_period
        self.reference_low, self.reference_high = reference_low, reference_high
        inf = np.float32(np.inf)
        self.observation_space = gym.spaces.Box(
            low=np.array([-inf, -inf, 0.0], dtype=np.float32),
            high=np.full(3, inf, dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = gym.spaces.Box(
            low=np.float32(-action_max), high=np.float32(action_max), shape=(1,), dtype=np.float32
        )
        self._h = self._integral = 0.0
        self._k = 0
        self._refs = np.zeros(1)

    def _reference(self, k: int) -> float:
        """``h_ref`` (m) at step ``k``."""
        return float(self._refs[min(k, self._refs.size - 1)])

    def _observation(self) -> NDArray[np.float32]:
        e = self._reference(self._k) - self._h
        return np.array([self._integral, e, self._h], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        h = float(options.get("h0", 0.0))
        while not 0.0 < h < 20.0:
            h = float(self.np_random.normal(10.0, 3.0))
        self._h, self._integral, self._k = h, 0.0, 0
        if "reference" in options:
            self._refs = np.asarray(options["reference"], dtype=np.float64).ravel()
        elif self.reference_period is None:
            self._refs = np.array([10.0])
        else:
            every = max(round(self.reference_period / self.ts), 1)
            levels = self.np_random.uniform(
                self.reference_low, self.reference_high, self.max_steps // every + 1
            )
            self._refs = np.repeat(levels, every)[: self.max_steps + 1]
        return self._observation(), {}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        v = float(np.clip(action[0], self.action_space.low[0], self.action_space.high[0]))
        e = self._reference(self._k) - self._h
        self._integral += self.ts * e
        self._h = advance(self._h, v, self.ts, p.substeps, p.b_over_area, p.a_over_area)
        self._k += 1
        obs = self._observation()
        terminated = bool(self._h <= 0.0 or self._h >= 20.0)
        reward = (10.0 if abs(obs[1]) < 0.1 else -1.0) - (100.0 if terminated else 0.0)
        truncated = self._k >= self.max_steps
        return obs, reward, terminated, truncated, {}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = WaterTankEnv

#: The card's agents on this environment.
RECIPES: dict[str, Recipe] = {
    "wtk-ddpg": Recipe(
        system="wtk",
        algo="ddpg",
        steps=150_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.95,
            tau=5e-3,
            batch_size=256,
            buffer_size=1_000_000,
            learning_starts=1000,
            n_steps=20,
        ),
        policy=dict(activation="tanh", net_arch=dict(pi=[3], qf=[50, 25])),
        noise=("ou", 0.01),
        stop_reward=2000.0,
        note=(
            "card: actor 3-FC3-tanh-FC1, critic FC50-FC25 (+ action FC25), lr 1e-4 / 1e-3, "
            "tau 1e-3, gamma 1.0, batch 64, buffer 1e6, OU sigma 0.3 (decay 1e-5), 5000 "
            "episodes (1.5M steps), stop at a 20-episode average of 1500. Here: at most 150k "
            "steps (a tenth), so lr 1e-3 for both, tau 5e-3; stop at 2000 (at 1500 the run "
            "stopped after 27k steps with S1 in only 70/100 RQ1 runs) "
            "and batch 256; gamma 0.95, the TD3 script's (gamma 1 with time-limit bootstrapping "
            "has no finite value; with 0.99 two runs reached S1 in only 72-78/100 RQ1 runs, with "
            "0.95 in 100/100); n-step 20 (the TD3 script's value; DDPG's is not in the card); "
            "OU sigma "
            "0.01 of the normalised range (0.5 units of V: the reward band is 0.1 m, and one "
            "0.1-s step of 5 units moves H by 0.125 m, so larger noise never lets it in)."
        ),
    ),
    "wtk-td3": Recipe(
        system="wtk",
        algo="td3",
        steps=150_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.95,
            tau=5e-3,
            batch_size=256,
            buffer_size=1_000_000,
            learning_starts=1000,
            policy_delay=1,
            n_steps=20,
            target_policy_noise=0.004,
            target_noise_clip=0.01,
        ),
        policy=dict(activation="tanh", net_arch=dict(pi=[3], qf=[50, 25]), weight_decay=1e-5),
        noise=("normal", 0.01),
        stop_reward=1500.0,
        note=(
            "card: actor 3-FC3-tanh-FC1, two critics FC50-FC25, Adam lr 1e-4 both, L2 1e-5 / "
            "2e-4, gamma 0.95, tau 1e-3, PolicyUpdateFrequency 1, batch 64, n-step 20; "
            "exploration and target-smoothing noise MATLAB defaults (std 0.2, limits +-0.5, "
            "in units of V). Here: 150k steps instead of 1.5M, so lr 1e-3, tau 5e-3, batch "
            "256; L2 1e-5 for both (one optimiser); policy_delay 1, n-step 20; target noise "
            "0.2 / clip 0.5 units of V (0.004 / 0.01 normalised); Gaussian exploration 0.01 "
            "normalised (0.5 units of V, see wtk-ddpg)."
        ),
    ),
}
