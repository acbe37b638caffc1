"""The LKA (lane keeping assist) DRL environment of the reference card §6, on the plant of
:mod:`stlfalsify.systems.lka` (``discretize``, ``advance``, ``drl_observation``: the same
compiled functions as the closed loops).

* **Observation** (6,), float32, unnormalised: ``[∫e1 dt, e1, ∫e2 dt, e2, e1', e2']`` (m s,
  m, rad s, rad, m/s, rad/s), the Mux order of the model's ``obsverations`` subsystem; the
  integrals are Forward-Euler, ``I_{k+1} = I_k + Ts e_k`` with output ``I_k``;
  ``e1' = Vx e2 + Vy`` and ``e2' = r - Vx rho`` are the continuous derivatives at the sample.
* **Action**: the front steering ``delta`` (rad) in ``[-0.5, 0.5]`` (the Saturation block
  behind the agent), held over the 0.1 s sample (the agent's sample time). DDPG and SAC:
  ``Box(-0.5, 0.5)``; A2C (and PPO, see below): ``discrete=True`` gives ``Discrete(11)`` over
  ``-0.5:0.1:0.5`` (``action_table``, 11 x 1; MATLAB's actor has 10 outputs for these 11
  values, card §6.3, so the port uses 11).
* **Reward** (the chart ``reward function``), from the state after the action:
  ``r0 = exp(-(3 eps)^2) + exp(-(2 eps')^2) + n`` with ``eps = |e1|``,
  ``n = -2 tanh(15 (eps - 0.75))`` for ``eps >= 0.75`` else ``-0.5 tanh(5 eps)``, then the
  "MSR" shaping against the previous reward ``r_prev`` (a Memory block, initial value 0):
  ``p = r0 + 1e-8``, ``q = r_prev + 1e-8``, ``x = (p - q) / min(|p|, |q|) + sign(p - q)``;
  ``r = p + (atan(x pi / 10) - sign(p - q)) |p|`` if ``x > 5``, else ``r0``. **By default
  ``eps' = |e1|`` as well**: the model wires the lateral error into both inputs (card §6.2),
  and that is the reward the paper's agents were trained on; ``fix_yaw_wiring=True`` uses
  ``eps' = |e2|`` (the evident intent). The chart also runs at t = 0 (``r_prev = 0``, the
  shaped value about ``pi/2 r0``); MATLAB's agent discards that first reward, so it only
  seeds ``r_prev`` here. The MPC-imitation and steering-penalty terms are computed but not
  added in the model, so not here either.
* **Termination**: none. The model computes ``|e1| > 1.5`` but sends it to a Terminator and
  feeds the agent a constant ``is_done = 0``, so episodes always run their ``maxsteps`` =
  150 steps (15 s at 0.1 s), then truncate; ``terminated`` is always ``False``.
* **Reset** (every training script's reset function): ``e1(0) ~ U(-0.5, 0.5)`` m,
  ``e2(0) ~ U(-0.1, 0.1)`` rad, ``Vx ~ U(10, 30)`` m/s (``vx_low``/``vx_high``),
  ``Vy(0) = r(0) = 0``, integrators 0. The road is the 15 m/s curvature profile whatever the
  speed (the artifact's ``md``, ``LKAParams.curvature_speed``; ``None`` recomputes it at each
  episode's ``Vx``). Reset options (evaluation) fix any of ``Vx`` (m/s), ``e1_initial`` (m),
  ``e2_initial`` (rad), the names of the closed loop's inputs.
* **Exogenous input during training**: the road curvature, the only one (no time-varying
  input exists for LKA).
* **Integration**: the exact ZOH step of the closed loops (the RL model integrates the same
  continuous plant at 0.1 s with Simulink's automatic fixed-step solver; card §10.1).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.lka import (
    DRL_STEERING_LIMIT,
    N_OBS,
    N_X,
    X_E1,
    X_E2,
    LKAParams,
    advance,
    discretize,
    drl_observation,
    road_curvature,
)

#: ``max_late_dev`` (m) of the training scripts: (lane width 3.7 - car width 2) / 2 - 0.1.
MAX_LATERAL_DEVIATION = 0.75
#: The A2C agent's finite action set ``-0.5:0.1:0.5`` (rad), one row per index.
ACTION_TABLE = np.round(np.linspace(-0.5, 0.5, 11), 12)[:, None]


def base_reward(lat_err: float, yaw_err: float) -> float:
    """The chart's reward before shaping, ``r0``, for ``lat_err = |e1|`` (m) and the yaw
    input ``yaw_err`` (the model feeds ``|e1|`` there too)."""
    if lat_err >= MAX_LATERAL_DEVIATION:
        penalty = -2.0 * math.tanh(15.0 * (lat_err - MAX_LATERAL_DEVIATION))
    else:
        penalty = -0.5 * math.tanh(5.0 * lat_err)
    return math.exp(-((3.0 * lat_err) ** 2)) + math.exp(-((2.0 * yaw_err) ** 2)) + penalty


def shaped_reward(r0: float, r_prev: float, eta: float = 5.0) -> float:
    """The chart's "MSR" shaping of ``r0`` against the previous reward ``r_prev``: a large
    relative rise (``x > eta``) is rewarded by up to ``(pi/2 - 1) |p|`` more; otherwise
    ``r0``."""
    p, q = r0 + 1e-8, r_prev + 1e-8
    lam = float(np.sign(p - q))
    smaller = min(abs(p), abs(q))
    x = (p - q) / smaller + lam if smaller > 0.0 else math.copysign(math.inf, p - q)
    if x > eta:
        return p + (math.atan(x * math.pi / (2.0 * eta)) - lam) * abs(p)
    return r0


class LaneKeepingEnv(gym.Env):
    """The lane keeping plant under an agent's steering (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: LKAParams | None = None,
        *,
        discrete: bool = False,
        vx_low: float = 10.0,
        vx_high: float = 30.0,
        fix_yaw_wiring: bool = False,
    ) -> None:
        self.params = params or LKAParams()
        self.ts = self.params.dt
        self.max_steps = round(self.params.horizon / self.ts)
        self.vx_low, self.vx_high = vx_low, vx_high
        self.fix_yaw_wiring = fix_yaw_wiring
        self._vehicle = self.params.vehicle()
        self._times = np.arange(self.max_steps + 1) * self.ts
        speed = self.params.curvature_speed
        self._fixed_road = None if speed is None else road_curvature(speed, self._times, self.ts)
        self.observation_space = gym.spaces.Box(
            low=-np.inf, high=np.inf, shape=(N_OBS,), dtype=np.float32
        )
        self.action_table: NDArray[np.float64] | None
        if discrete:
            self.action_space = gym.spaces.Discrete(ACTION_TABLE.shape[0])
            self.action_table = ACTION_TABLE
        else:
            self.action_space = gym.spaces.Box(
                low=np.float32(-DRL_STEERING_LIMIT),
                high=np.float32(DRL_STEERING_LIMIT),
                shape=(1,),
                dtype=np.float32,
            )
            self.action_table = None
        self._x, self._x_next = np.zeros(N_X), np.zeros(N_X)
        self._obs = np.zeros(N_OBS)
        self._vx = 15.0
        self._road = np.zeros(self.max_steps + 1)
        self._ad, self._bd, self._bvd = discretize(self._vx, self._vehicle, self.ts)
        self._integral_e1 = self._integral_e2 = self._r_prev = 0.0
        self._k = 0

    def _observation(self) -> NDArray[np.float32]:
        drl_observation(
            self._vx,
            self._x,
            self._integral_e1,
            self._integral_e2,
            self._road[self._k],
            self._obs,
        )
        return self._obs.astype(np.float32)

    def _reward(self) -> float:
        """The chart's reward at the current state; updates the Memory block ``r_prev``."""
        lat_err = abs(self._x[X_E1])
        yaw_err = abs(self._x[X_E2]) if self.fix_yaw_wiring else lat_err
        self._r_prev = shaped_reward(base_reward(lat_err, yaw_err), self._r_prev)
        return self._r_prev

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        e1 = float(options.get("e1_initial", rng.uniform(-0.5, 0.5)))
        e2 = float(options.get("e2_initial", rng.uniform(-0.1, 0.1)))
        self._vx = float(options.get("Vx", rng.uniform(self.vx_low, self.vx_high)))
        if not self._vx > 0:
            raise ValueError(f"lka: Vx must be positive, got {self._vx}")
        if self._fixed_road is None:
            self._road = road_curvature(self._vx, self._times, self.ts)
        else:
            self._road = self._fixed_road
        self._ad, self._bd, self._bvd = discretize(self._vx, self._vehicle, self.ts)
        self._x[:] = 0.0
        self._x[X_E1], self._x[X_E2] = e1, e2
        self._integral_e1 = self._integral_e2 = self._r_prev = 0.0
        self._k = 0
        self._reward()  # the chart at t = 0: seeds r_prev, discarded by the agent
        return self._observation(), {"Vx": self._vx}

    def step(
        self, action: NDArray[np.float32] | int
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self.action_table is None:
            delta = float(np.asarray(action, dtype=np.float64).ravel()[0])
        else:
            delta = float(self.action_table[int(action), 0])
        delta = min(max(delta, -DRL_STEERING_LIMIT), DRL_STEERING_LIMIT)
        x = self._x
        self._integral_e1 += self.ts * x[X_E1]
        self._integral_e2 += self.ts * x[X_E2]
        advance(self._ad, self._bd, self._bvd, x, delta, self._road[self._k], self._x_next)
        self._x, self._x_next = self._x_next, x
        self._k += 1
        obs = self._observation()
        reward = self._reward()
        truncated = self._k >= self.max_steps
        return obs, reward, False, truncated, {}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = LaneKeepingEnv

#: The card's agents on this environment (card §6.3; PPO has no training script).
RECIPES: dict[str, Recipe] = {
    "lka-ddpg": Recipe(
        system="lka",
        algo="ddpg",
        steps=200_000,
        hyper=dict(
            learning_rate=1e-4,
            gamma=0.99,
            tau=1e-3,
            batch_size=128,
            buffer_size=1_000_000,
            learning_starts=1000,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[64, 128, 256, 64], qf=[64, 128, 256, 64]),
            weight_decay=1e-4,
        ),
        noise=("ou", 0.316),
        note=(
            "card: actor 6-FC64-FC128-FC256-FC64-FC1-tanh-x0.5, critic state FC64-FC128 + "
            "action FC128, add, FC256-FC64-FC1; lr 1e-4 / 1e-3, grad threshold 1, L2 1e-4, "
            "tau 1e-3, buffer 1e6, NumStepsToLookAhead 10, batch 128, OU sigma 0.158 rad "
            "(decay 1e-5), discount not set (MATLAB's default 0.99). Here: one lr 1e-4 (the "
            "actor's), weight decay 1e-4 on both, OU sigma 0.316 of the normalised range "
            "(0.158 rad / 0.5 rad), ReLU hidden layers (the card names no activation; the "
            "MathWorks examples use ReLU), the critic widths of the state path on [s, a]; no "
            "gradient clipping, noise decay or n-step returns (the recipes rule); "
            "learning_starts 1000; 200k steps (1333 episodes; 172 steps/s of CPU on one core, "
            "about 19 minutes)."
        ),
    ),
    "lka-sac": Recipe(
        system="lka",
        algo="sac",
        steps=160_000,
        hyper=dict(
            learning_rate=1e-3,
            gamma=0.5,
            tau=1e-3,
            batch_size=256,
            buffer_size=1_000_000,
            learning_starts=1000,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[128, 64, 32], qf=[128, 64, 32]),
            weight_decay=1e-5,
        ),
        note=(
            "card: actor 6-FC128, then mean FC64-FC32-FC1 and std FC64-FC32-FC1-softplus; "
            "two critics state FC128-FC64 + action FC128-FC64, add, FC32-FC1; Adam lr 1e-3 "
            "both, L2 1e-5 / 2e-4, grad threshold 1, buffer 1e6, discount 0.5, "
            "NumStepsToLookAhead 40, batch 256, stochastic exploitation. Here: SB3's actor has "
            "one trunk, so pi=[128, 64, 32] feeds linear mean and log-std heads (MATLAB's "
            "separate mean and std paths share it), qf=[128, 64, 32], ReLU; weight decay 1e-5 "
            "for both (one optimiser setting); tau 1e-3 and automatic entropy tuning with "
            "target -1 (MATLAB's defaults); no gradient clipping or n-step returns; "
            "learning_starts 1000; the exported policy is the deterministic (tanh-squashed "
            "mean) action, not MATLAB's sampled one; 160k steps (1067 episodes; 136 steps/s "
            "of CPU on one core, about 20 minutes)."
        ),
    ),
    "lka-a2c": Recipe(
        system="lka",
        algo="a2c",
        steps=1_200_000,
        hyper=dict(
            learning_rate=8e-3,
            gamma=0.5,
            n_steps=10,
            gae_lambda=1.0,
            ent_coef=0.1,
            max_grad_norm=1.0,
            use_rms_prop=False,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=[128], vf=[128])),
        env_options=dict(discrete=True),
        note=(
            "card: actor 6-FC128-FC10-softmax over the 11 actions -0.5:0.1:0.5 (a mismatch; "
            "11 outputs here), critic 6-FC128-FC1, lr 8e-3 both, grad threshold 1, discount "
            "0.5, EntropyLossWeight 0.1, NumStepsToLookAhead 10, 8000 max episodes. Here: "
            "Discrete(11), pi=[128] and vf=[128], ReLU, lr 8e-3, Adam (use_rms_prop False, "
            "MATLAB's optimiser), max_grad_norm 1 (SB3 clips the global norm), n_steps 10 "
            "with gae_lambda 1 (plain n-step returns like MATLAB's A2C), ent_coef 0.1, SB3's "
            "vf_coef 0.5; 1.2M steps = MATLAB's 8000 episodes (1790 steps/s of CPU on one "
            "core, about 11 minutes)."
        ),
    ),
    "lka-ppo": Recipe(
        system="lka",
        algo="ppo",
        steps=1_200_000,
        hyper=dict(
            learning_rate=8e-3,
            gamma=0.5,
            n_steps=512,
            batch_size=128,
            n_epochs=3,
            clip_range=0.2,
            gae_lambda=0.95,
            ent_coef=0.1,
            max_grad_norm=1.0,
            normalize_advantage=False,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=[128], vf=[128])),
        env_options=dict(discrete=True),
        note=(
            "no training script in the artifact (card §6.3); the shipped agent, dated 9_18 "
            "like the A2C and SAC ones, is assumed to share the A2C script's set-up: "
            "Discrete(11) over -0.5:0.1:0.5, pi=[128] and vf=[128], ReLU, lr 8e-3, discount "
            "0.5, entropy weight 0.1, gradient norm 1; the PPO-only options are MATLAB's "
            "rlPPOAgentOptions defaults (ExperienceHorizon 512 = n_steps, MiniBatchSize 128, "
            "NumEpoch 3, ClipFactor 0.2, GAEFactor 0.95, no advantage normalisation); 1.2M "
            "steps = 8000 episodes (2600 steps/s of CPU on one core, about 8 minutes)."
        ),
    ),
}
