"""The CSTR DRL environment of the reference card §6, on the closed loop's own functions
(:func:`~stlfalsify.systems.cstr.measure`, :func:`~stlfalsify.systems.cstr.observe`,
:func:`~stlfalsify.systems.cstr.regulate`, :func:`~stlfalsify.systems.cstr.advance`: the
plant, the EKF and the change-rate regulator of ``cstr-ddpg`` / ``cstr-ppo`` / ``cstr-td3``).

* **Step** ``k`` (``Ts = dt = 0.1`` s): the agent's action ``a_k`` (K) passes the change-rate
  regulator, ``Tc_k = clip(a_k, Tc_{k-1} - 5, Tc_{k-1} + 5)`` with ``Tc_{-1} = 300``; the EKF
  predicts with ``u_k = (CA_i, T_i, Tc_k)`` and the plant runs 0.1 s; then ``RC_{k+1} =
  CA + dist_{k+1}`` is measured and the EKF corrected with it.
* **Observation** (7,), float32, unbounded, no normalisation: the EKF estimate ``x(k|k) =
  (T_hat, CA_hat, dist_hat)`` (K, kgmol/m³, kgmol/m³), the reference ``r``, the feed
  concentration ``CA_i``, the feed temperature ``T_i`` (K) and the signed ``r - RC``.
* **Action**: continuous (DDPG, TD3) ``Tc`` in ``[300, 500]`` K, the card's tanh actor scaled
  by ``100 (.) + 400``; or, ``discrete=True`` (PPO), ``Discrete(16)`` with ``action_table``
  ``300, 302, ..., 330`` K (the card's ``rlFiniteSetSpec(300:2:330)``).
* **Reward** ``3 exp(-e) - 2 tanh(e / 1.5) + 1[e < 1.5]`` with ``e = |r - RC|`` after the
  action (at ``k + 1``), at most 4 per step; no termination penalty (the card's chart has none).
  ``info["Tc"]`` is the regulated ``Tc_k`` (K) that was applied.
* **Termination** ``RC < 0`` or ``RC > 10`` (the ungated ``isdone`` of the RQ2 RL models,
  which the missing training model probably had, card §6; ``terminate=False`` gives the
  never-terminating RQ1 gate); episode ``horizon`` 30 s = 300 steps, then truncation.
* **Reset**: no randomised state (the training scripts' ``ResetFcn`` is commented out): the
  plant and the EKF start from the card's ``x0``, the regulator from 300 K. The training
  input is RQ1's random disturbance: ``dist ~ U[dist_min, dist_max]`` = U[0, 0.5] redrawn
  every ``dist_period`` = 5 s (``change_freq``; new values at t = 0, 5, ..., 30). The
  reference and the feed step are the fixed signals of ``cstr-t``. Reset option (for
  evaluation): ``dist``, the disturbance per grid step (kgmol/m³, a scalar or an array from
  t = 0, its last value held).

Deviations from MATLAB: the training model ``CSTR_RL.slx`` is not in the artifact; this
interface is the evaluation models' (card §6), with the ungated termination. The observation
is float32 (gymnasium's Box; the environment integrates in float64 and rounds only what it
returns) and is not normalised here (MATLAB's ``'Normalization','none'``); the recipes put the
fixed scaling ``OBS_OFFSET``/``OBS_SCALE`` in front of every agent's networks, exported
with them (raw, ``T_hat`` ~ 300-380 K would enter the ReLU layers). The continuous action
box is the card's tanh range; the regulator's memory ``Tc_{k-1}`` is not observed (as in
MATLAB). The agents act every 0.1 s, the grid step, so one environment step is one step of
the closed loop
(:func:`~stlfalsify.systems.cstr._simulate_batch_drl`), on the same functions.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.base import time_grid
from stlfalsify.systems.cstr import CSTRParams, advance, measure, observe, regulate

#: Fixed observation scaling of every CSTR agent, ``(o - offset) / scale``: T_hat
#: (300-380 K), CA_hat (0-10), dist_hat (0-0.5), r (2-8.57), CA_i (10), T_i (298.15 K),
#: r - RC (about +-5). Without it, DDPG on the raw observations (T_hat ~ 340 next to
#: dist_hat ~ 0.25) diverged to NaN weights within 30k steps: SB3's DDPG/TD3 have no
#: gradient clipping (MATLAB's threshold 1); PPO plateaued at a worse optimum.
OBS_OFFSET = (340.0, 5.0, 0.25, 5.0, 10.0, 298.15, 0.0)
OBS_SCALE = (40.0, 5.0, 0.25, 3.0, 1.0, 1.0, 2.0)
#: Action bounds (K): continuous box, and the discrete set's upper end.
TC_LOW, TC_HIGH, TC_HIGH_DISCRETE = 300.0, 500.0, 330.0


def reward(error: float) -> float:
    """The card's reward for the tracking error ``error = |r - RC|`` (kgmol/m³)."""
    return 3.0 * np.exp(-error) - 2.0 * np.tanh(error / 1.5) + (1.0 if error < 1.5 else 0.0)


class CSTREnv(gym.Env):
    """The CSTR under an agent's coolant temperature command (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: CSTRParams | None = None,
        *,
        horizon: float = 30.0,
        discrete: bool = False,
        terminate: bool = True,
        dist_period: float = 5.0,
    ) -> None:
        self.params = p = params or CSTRParams()
        self.ts = p.dt  # s, the agent sample time
        self.max_steps = round(horizon / self.ts)
        self.terminate = terminate
        self.dist_period = dist_period
        times = time_grid(horizon, p.dt)
        self._r, self._ca_feed = p.reference(times), p.feed(times)
        self._plant, self._model, self._ctrl = p.plant(), p.model(), p.controller()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(7,), dtype=np.float32)
        if discrete:
            #: Physical action (K) of each discrete index, (16, 1).
            self.action_table = np.arange(TC_LOW, TC_HIGH_DISCRETE + 1.0, 2.0)[:, None]
            self.action_space = gym.spaces.Discrete(self.action_table.shape[0])
        else:
            self.action_table = None
            self.action_space = gym.spaces.Box(
                np.float32(TC_LOW), np.float32(TC_HIGH), shape=(1,), dtype=np.float32
            )
        self._obs = np.zeros(7)
        self._xh = np.zeros(3)
        self._cov = np.zeros((3, 3))
        self._dist = np.zeros(1)
        self._t = self._ca = self._tc = self._rc = 0.0
        self._k = 0

    def _disturbance(self, k: int) -> float:
        """``dist`` (kgmol/m³) at step ``k``."""
        return float(self._dist[min(k, self._dist.size - 1)])

    def _measure(self) -> NDArray[np.float32]:
        """Measure ``RC`` at the current step, correct the EKF, build the observation."""
        k = self._k
        self._rc = measure(self._ca, self._disturbance(k), self._xh, self._cov, self._ctrl)
        observe(self._xh, self._r[k], self._ca_feed[k], self.params.t_feed, self._rc, self._obs)
        return self._obs.astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        p = self.params
        if "dist" in options:
            self._dist = np.atleast_1d(np.asarray(options["dist"], dtype=np.float64)).ravel()
        else:
            every = max(round(self.dist_period / p.dt), 1)
            levels = self.np_random.uniform(p.dist_min, p.dist_max, self.max_steps // every + 1)
            self._dist = np.repeat(levels, every)[: self.max_steps + 1]
        self._t, self._ca = p.t0, p.ca0
        self._xh = np.array([p.t0, p.ca0, 0.0])
        self._cov = p.p0 * np.eye(3)
        self._tc = p.regulator_tc0
        self._k = 0
        return self._measure(), {}

    def step(
        self, action: NDArray[np.float32] | int
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        if self.action_table is None:
            a = float(np.clip(np.asarray(action).ravel()[0], TC_LOW, TC_HIGH))
        else:
            a = float(self.action_table[int(action), 0])
        self._tc = regulate(a, self._tc, p.regulator_rate)
        k = self._k
        self._t, self._ca = advance(
            self._t,
            self._ca,
            self._xh,
            self._cov,
            self._ca_feed[k],
            p.t_feed,
            self._tc,
            self._plant,
            self._model,
            self._ctrl,
            p.substeps,
        )
        self._k += 1
        obs = self._measure()
        error = abs(self._r[self._k] - self._rc)
        terminated = self.terminate and bool(self._rc < 0.0 or self._rc > 10.0)
        truncated = self._k >= self.max_steps
        return obs, float(reward(error)), terminated, truncated, {"Tc": self._tc}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = CSTREnv

#: The paper's agents on this environment (card §6; A2C is scripted but not reported).
RECIPES: dict[str, Recipe] = {
    "cstr-ddpg": Recipe(
        system="cstr",
        algo="ddpg",
        steps=250_000,
        hyper=dict(
            learning_rate=1e-4,
            gamma=0.99,
            tau=1e-3,
            batch_size=64,
            buffer_size=1_000_000,
            learning_starts=1000,
        ),
        policy=dict(
            activation="relu", net_arch=dict(pi=[64, 32], qf=[64, 32, 16]), weight_decay=1e-4
        ),
        noise=("ou", 0.05),
        obs_offset=OBS_OFFSET,
        obs_scale=OBS_SCALE,
        note=(
            "card: actor 7-FC64-ReLU-FC32-ReLU-FC1-tanh-(x100+400), critic s-FC64-FC32 (+ a-FC32),"
            " add, FC16, FC1; lr 1e-4 / 1e-3, grad-clip 1, L2 1e-4 both, tau 1e-3, gamma 0.99 (MW "
            "default), buffer 1e6, batch 64, n-step 20, OU sigma 0.6 K (decay 1e-5). Carried over:"
            " sizes (qf [64, 32, 16]: the state path, then the joint FC16), ReLU, lr 1e-4 (the "
            "actor's), L2 1e-4 (weight_decay), tau, gamma, buffer, batch. Dropped: grad-clip, "
            "n-step, noise decay. Chosen: OU sigma 0.05 of the normalised range = 5 K, the "
            "regulator's step (MATLAB's 0.6 K would be 0.006, too little to explore), "
            "learning_starts 1000. 250k steps (833 episodes; MATLAB ran 5000): 246 steps/s CPU on "
            "one core measured (3000-step run), about 17 minutes."
        ),
    ),
    "cstr-td3": Recipe(
        system="cstr",
        algo="td3",
        steps=200_000,
        hyper=dict(
            learning_rate=1e-4,
            gamma=0.95,
            tau=0.005,
            batch_size=64,
            buffer_size=10_000,
            learning_starts=1000,
            policy_delay=1,
            target_policy_noise=0.1,
            target_noise_clip=0.25,
        ),
        policy=dict(
            activation="relu", net_arch=dict(pi=[64, 32], qf=[64, 32, 16]), weight_decay=1e-5
        ),
        noise=("normal", 0.05),
        obs_offset=OBS_OFFSET,
        obs_scale=OBS_SCALE,
        note=(
            "card: actor as DDPG, two critics s-FC64-FC32 (+ a-FC64-FC32), add, FC16, FC1; Adam lr"
            " 1e-4 both, grad-clip 1, L2 1e-5 / 2e-4, gamma 0.95, tau 0.005, PolicyUpdateFrequency"
            " 1, TargetUpdateFrequency 2, batch 64, n-step 2; noise and buffer MW defaults "
            "(not in the card; the toolbox docs: Gaussian 0.1 K, target smoothing 0.2 K clipped "
            "at 0.5 K, buffer 1e4). Carried over: "
            "sizes (qf [64, 32, 16]), ReLU, lr, gamma, tau, batch, buffer 10000, L2 1e-5 (the "
            "actor's; one optimiser setting), policy_delay 1 (the actor's frequency; SB3 updates "
            "the targets with the actor, so they move every step, not every 2). Dropped: "
            "grad-clip, n-step. Chosen: Gaussian exploration 0.05 (5 K) and target smoothing 0.1 "
            "clipped at 0.25 (MATLAB's defaults in proportion to the exploration; 0.1 K would be "
            "0.001), learning_starts 1000. 200k steps (667 episodes): 192 steps/s CPU on one core "
            "measured, about 17 minutes."
        ),
    ),
    "cstr-ppo": Recipe(
        system="cstr",
        algo="ppo",
        steps=1_500_000,
        hyper=dict(
            learning_rate=1e-3,
            n_steps=512,
            batch_size=256,
            n_epochs=1,
            gamma=0.99,
            gae_lambda=0.95,
            clip_range=0.2,
            ent_coef=0.01,
            max_grad_norm=1.0,
            normalize_advantage=False,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=[256, 128, 64], vf=[256, 128, 64])),
        env_options=dict(discrete=True),
        obs_offset=OBS_OFFSET,
        obs_scale=OBS_SCALE,
        flush_denormal=True,
        note=(
            "card: actor 7-FC256-FC128-FC64-FC16-softmax over 300:2:330 K, critic "
            "FC256-FC128-FC64-FC1, ReLU, lr 8e-3 both, grad-clip 1, ExperienceHorizon 512, "
            "MiniBatch 256, NumEpoch 1, gamma 0.99, GAE; clip, lambda, entropy MW defaults (0.2, "
            "0.95, 0.01); stochastic exploitation. Carried over: sizes (separate pi / vf), ReLU, "
            "max_grad_norm 1, n_steps 512, batch 256, n_epochs 1, gamma, gae_lambda 0.95, clip"
            " 0.2, ent_coef 0.01, no advantage normalisation (MATLAB's default). Not carried: the "
            "stochastic exploitation (the exported policy is the argmax). Changed: lr 1e-3 "
            "(the card's 8e-3 settled on Tc 328 K, RQ1 S1 0.16, episode reward about 241; "
            "1e-3 on raw observations plateaued at about 515 within 150k steps, S1 0.76) and "
            "the continuous agents' fixed observation scaling (OBS_OFFSET, OBS_SCALE: raw, "
            "T_hat ~ 340 K sat beside dist_hat ~ 0.25 in front of ReLU layers), which reached "
            "about 850 and RQ1 S1 1.00; flush_denormal (Recipe). 1.5M steps = MATLAB's 5000 "
            "episodes: 11 minutes at 2200 steps/s."
        ),
    ),
}
