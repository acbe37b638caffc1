"""The AFC (abstract fuel control) DRL environment of the reference card §6, on the closed
loop's own functions (:func:`~stlfalsify.systems.afc.initial_state`,
:func:`~stlfalsify.systems.afc.set_fuel`, :func:`~stlfalsify.systems.afc.advance`,
:func:`~stlfalsify.systems.afc.observe`: the plant and the background controller of
``afc-ddpg`` / ``afc-ppo`` / ``afc-a2c``).

* **Step** ``k`` (``Ts = agent_ts`` = 0.1 s, ten 10 ms controller ticks): the agent's fuel
  command ``a_k`` (g/s), saturated to ``[0.13, 1.66]`` (the model's Saturation block), is
  the fuel entering the wall wetting until the next sample (``control_switch = 0``: no
  injector tolerance); the traditional ``AF_Controller`` keeps running in the background
  (its ``AFref`` is observed).
* **Observation**, float32, unbounded, no normalisation (MATLAB's ``'none'``): ``[omega,
  theta, MAF, af_meas, AFref, AF, mu^-]`` (rad/s, deg, g/s, -, -, -, -), the Mux of the
  model's ``generate observations``; ``observations=6`` (DDPG, the 6-observation models)
  drops ``mu^-``. ``mu^- = |AF - AFref| / AFref`` one controller tick (10 ms) before the
  sample, the model's Memory block at MATLAB's largest solver step (0 at t = 0).
* **Action**: ``Box(0.13, 1.66)`` g/s, the card's ``rlNumericSpec`` (the actors' tanh +
  scaling layer map onto the same box).
* **Reward**, from the state after the action, with ``mu = mu^-`` and ``max_mu``:

  - ``"A"`` (default; R-A of the PPO/A2C training model ``AFC_RL``):
    ``1.5 exp(-16 mu) - 1[mu > max_mu] tanh(2.5 (mu - max_mu)) - 0.01 |a_k| -
    0.01 |a_k - a_{k-1}|`` (the model's two Memory blocks: the action just applied and the
    one before, ``a_{-1} = 0``);
  - ``"C"`` (R-C, the 6-observation DDPG evaluation and hybrid models):
    ``5 exp(-10 mu) + (-5 tanh(5 (mu - max_mu)) if mu > max_mu else 1)``;
  - ``"D"`` (R-D, the DDPG falsification model): ``r0 = exp(-(25 mu)^2) + (-tanh(2.5 (mu -
    max_mu)) if mu > max_mu else 1)``, then the "MSR" shaping against the previous reward
    (:func:`shaped_reward`; the chart also runs at t = 0 and only seeds ``r_prev`` there).

  The card's R-B (the PPO/A2C evaluation model E7) is not offered: the reward of an
  evaluation model does not influence behaviour, and no training model has it.
* **Termination** ``mu^- > mu_tol and t > time_tol`` (``t`` the time after the step), no
  terminal penalty (the card's reward has none); episode ``horizon`` 30 s (300 steps at
  0.1 s), then truncation. Per agent (card §6): DDPG ``max_mu`` / ``mu_tol`` /
  ``time_tol`` = 0.03 / 0.1 / 5, PPO and A2C 0.1 / 0.2 / 3 (the defaults).
* **Reset**: the card's fixed initial state (``theta_f = 0``, ``p_m = p_hat = 0.982`` bar,
  ``m_p = 0.0112`` g, ``x1 = x2 = 14.7``, controller in start-up mode; the training
  scripts have no reset function). The training inputs are the RQ1 random blocks (the
  training model's input source is not shipped, card §6): ``Pedal_Angle ~ U[8.8, 69]`` deg
  and ``Engine_Speed ~ U[900, 1100]`` rpm, a new value every ``input_period`` = 2 s from
  t = 0, held over each 0.1 s grid interval like the closed loops' inputs. Reset options
  (for evaluation): ``pedal`` (deg) and ``speed`` (rpm) per grid step of ``params.dt``
  (scalars or arrays from t = 0, the last value held).

Deviations from MATLAB: the plant is the closed loops' fixed-step scheme
(:mod:`stlfalsify.systems.afc`, 2 ms semi-implicit steps) instead of ode15s, so ``mu^-`` is
exactly one tick old; which reward trained the shipped DDPG agent is unknown (card §6), R-C
is its default here (the DDPG evaluation model and every hybrid carry it, only the two DDPG
falsification models R-D); A2C's script samples at 0.01 s (card §3), whether the shipped
agent does is unknown; every recipe here uses 0.1 s (``agent_ts``: the RQ1 sampling; at
0.01 s, 3000-step episodes would leave a 20-minute budget about 300 episodes, and the A2C
network would cost ten times more in the closed loop).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.afc import (
    N_CTRL,
    N_OBS,
    N_STATE,
    S_MUPREV,
    AFCParams,
    advance,
    controller_array,
    initial_state,
    observe,
    plant_array,
    set_fuel,
)

REWARDS = ("A", "C", "D")
#: The DDPG agent's fixed observation scaling ``(o - offset) / scale`` (``Recipe.obs_offset``
#: / ``obs_scale``) of ``[omega, theta, MAF, af_meas, AFref, AF]``: about the mean and
#: standard deviation under a stoichiometric fuel command on the training inputs (omega
#: 94-115 rad/s, theta 0-69 deg, MAF 0.8-10 g/s, AF 12.7-32; AFref is the constant 14.7).
OBS_OFFSET = (105.0, 39.0, 6.5, 14.7, 14.7, 14.7)
OBS_SCALE = (10.0, 20.0, 2.0, 2.0, 1.0, 2.0)
#: The same for the 7-observation agents (``mu^-`` appended, scaled by 0.1).
PG_OBS_OFFSET = (*OBS_OFFSET, 0.0)
PG_OBS_SCALE = (*OBS_SCALE, 0.1)


def base_reward(variant: str, mu: float, max_mu: float, a: float, a_prev: float) -> float:
    """The card's reward ``variant`` (``"A"``, ``"C"`` or ``"D"``, before R-D's shaping) for
    the delayed ``mu``, the threshold ``max_mu`` and the actions ``a`` (just applied) and
    ``a_prev`` (the one before), g/s."""
    over = mu > max_mu
    if variant == "A":
        penalty = math.tanh(2.5 * (mu - max_mu)) if over else 0.0
        return 1.5 * math.exp(-16.0 * mu) - penalty - 0.01 * abs(a) - 0.01 * abs(a - a_prev)
    if variant == "C":
        return 5.0 * math.exp(-10.0 * mu) + (-5.0 * math.tanh(5.0 * (mu - max_mu)) if over else 1.0)
    return math.exp(-((25.0 * mu) ** 2)) + (-math.tanh(2.5 * (mu - max_mu)) if over else 1.0)


def shaped_reward(r0: float, r_prev: float, eta: float = 5.0) -> float:
    """R-D's "MSR" shaping of ``r0`` against the previous reward ``r_prev``: with
    ``p = r0 + 1e-8``, ``q = r_prev + 1e-8``, ``x = (p - q) / min(|p|, |q|) + sign(p - q)``,
    ``p + (atan(x pi / (2 eta)) - sign(p - q)) |p|`` if ``x > eta``, else ``r0``."""
    p, q = r0 + 1e-8, r_prev + 1e-8
    lam = float(np.sign(p - q))
    smaller = min(abs(p), abs(q))
    x = (p - q) / smaller + lam if smaller > 0.0 else math.copysign(math.inf, p - q)
    if x > eta:
        return p + (math.atan(x * math.pi / (2.0 * eta)) - lam) * abs(p)
    return r0


class FuelControlEnv(gym.Env):
    """The AFC plant under an agent's fuel command (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: AFCParams | None = None,
        *,
        observations: int = 7,
        reward: str = "A",
        max_mu: float = 0.1,
        mu_tol: float = 0.2,
        time_tol: float = 3.0,
        horizon: float = 30.0,
        input_period: float = 2.0,
        pedal_low: float = 8.8,
        pedal_high: float = 69.0,
        speed_low: float = 900.0,
        speed_high: float = 1100.0,
    ) -> None:
        if observations not in (6, 7):
            raise ValueError(f"afc: observations must be 6 or 7, got {observations}")
        if reward not in REWARDS:
            raise ValueError(f"afc: reward must be one of {REWARDS}, got {reward!r}")
        p = self.params = params or AFCParams()
        self.n_obs, self.reward_variant = observations, reward
        self.max_mu, self.mu_tol, self.time_tol = max_mu, mu_tol, time_tol
        self.ts = p.agent_ts
        self._every = p.ticks_per_agent_sample
        self._ticks = p.ticks_per_sample
        self.max_steps = round(horizon / self.ts)
        n_ticks = self.max_steps * self._every
        self._n_grid = -(-n_ticks // self._ticks) + 1  # grid samples covering the episode
        self._input_every = max(round(input_period / p.dt), 1)
        self.pedal_range, self.speed_range = (pedal_low, pedal_high), (speed_low, speed_high)
        self._plant, self._ctrl = plant_array(p), controller_array(p)
        self._h = p.controller_ts / p.substeps
        self._hist = np.empty(n_ticks * p.substeps + 1)
        self._hleft = np.empty(n_ticks * p.substeps + 1)
        self._state, self._z = np.empty(N_STATE), np.empty(N_CTRL)
        self._obs = np.empty(N_OBS)
        self.observation_space = gym.spaces.Box(
            low=-np.inf, high=np.inf, shape=(observations,), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(
            low=np.float32(p.fuel_min), high=np.float32(p.fuel_max), shape=(1,), dtype=np.float32
        )
        self._pedal = np.full(1, pedal_low)
        self._speed = np.full(1, speed_low)
        self._tick = 0
        self._a_prev = self._r_prev = 0.0

    def _input(self, signal: NDArray[np.float64], tick: int) -> float:
        """The input on the grid interval containing controller tick ``tick``."""
        return float(signal[min(tick // self._ticks, signal.size - 1)])

    def _observation(self) -> NDArray[np.float32]:
        t = self._tick * self.params.controller_ts
        speed = self._input(self._speed, self._tick)
        observe(self._state, self._z, speed, t, self._plant, self._obs)
        return self._obs[: self.n_obs].astype(np.float32)

    def _draw(self, low: float, high: float) -> NDArray[np.float64]:
        levels = self.np_random.uniform(low, high, self._n_grid // self._input_every + 1)
        return np.repeat(levels, self._input_every)[: self._n_grid]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        self._pedal = self._draw(*self.pedal_range)
        self._speed = self._draw(*self.speed_range)
        if "pedal" in options:
            self._pedal = np.atleast_1d(np.asarray(options["pedal"], dtype=np.float64)).ravel()
        if "speed" in options:
            self._speed = np.atleast_1d(np.asarray(options["speed"], dtype=np.float64)).ravel()
        self._tick = 0
        initial_state(self._state, self._z, self._speed[0], self._plant, self._ctrl, self._h)
        self._a_prev = 0.0
        self._r_prev = 0.0
        if self.reward_variant == "D":  # the chart at t = 0 (mu^- = 0) seeds r_prev
            self._r_prev = shaped_reward(base_reward("D", 0.0, self.max_mu, 0.0, 0.0), 0.0)
        return self._observation(), {}

    def fuel(self, action: NDArray[np.float32]) -> float:
        """The plant fuel (g/s) of ``action``: the model's Saturation ``[0.13, 1.66]``."""
        p = self.params
        return min(max(float(np.asarray(action).ravel()[0]), p.fuel_min), p.fuel_max)

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        a = self.fuel(action)
        set_fuel(self._state, self._hist, a)
        left = self._every
        while left > 0:  # in pieces that do not cross a grid step (inputs change there)
            n = min(left, self._ticks - self._tick % self._ticks)
            advance(
                self._state,
                self._z,
                self._hist,
                self._hleft,
                self._input(self._pedal, self._tick),
                self._input(self._speed, self._tick),
                a,
                False,
                n,
                self._tick,
                p.substeps,
                self._plant,
                self._ctrl,
            )
            self._tick += n
            left -= n
        obs = self._observation()
        mu = float(self._state[S_MUPREV])
        r = base_reward(self.reward_variant, mu, self.max_mu, a, self._a_prev)
        if self.reward_variant == "D":
            r = shaped_reward(r, self._r_prev)
            self._r_prev = r
        self._a_prev = a
        t = self._tick * p.controller_ts
        terminated = bool(mu > self.mu_tol and t > self.time_tol + 1e-9)
        truncated = self._tick >= self.max_steps * self._every
        return obs, r, terminated, truncated, {"fuel": a}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = FuelControlEnv

#: The DDPG agent's environment (card §6: 6 observations; R-C, see the module docstring).
_DDPG_ENV = dict(observations=6, reward="C", max_mu=0.03, mu_tol=0.1, time_tol=5.0)
#: The PPO and A2C agents' environment (the training model AFC_RL: 7 observations, R-A).
_PG_ENV = dict(observations=7, reward="A", max_mu=0.1, mu_tol=0.2, time_tol=3.0)

#: The paper's agents on this environment.
RECIPES: dict[str, Recipe] = {
    "afc-ddpg": Recipe(
        system="afc",
        algo="ddpg",
        steps=100_000,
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
        noise=("ou", 0.1),
        env_options=_DDPG_ENV,
        obs_offset=OBS_OFFSET,
        obs_scale=OBS_SCALE,
        flush_denormal=True,
        note=(
            "card: actor 6-FC64-FC128-FC256-FC64-FC1 (ReLU)-tanh-scale (0.765, 0.895), critic "
            "state FC64-FC128 + action FC128, add, FC256-FC64-FC1; lr critic 1e-3 / actor "
            "1e-4, gradient threshold 1 / 1, L2 1e-4 / 1e-4, tau 1e-3, buffer 1e6, n-step 20, "
            "batch 128, OU sigma 0.242 g/s (decay 1e-5), gamma MATLAB's default 0.99; 8000 "
            "episodes of 300 steps. Carried over: sizes (qf [64, 128, 256, 64]: the state "
            "path, then the joint layers, on [s, a]), ReLU, weight_decay 1e-4, gamma, buffer, "
            "n_steps 20, batch 128. Changed after a 40k-step run with the card's lr 1e-4, tau "
            "1e-3, raw observations and OU sigma 0.316 (0.242 g/s) made no progress (every "
            "episode ended at the mu tolerance at 5.1 s): lr 1e-3 (the critic's), tau 5e-3, "
            "scaled observations (OBS_OFFSET / OBS_SCALE; MATLAB's are raw) and OU sigma 0.1 "
            "of the normalised range (0.077 g/s, about MATLAB's sigma after its decay of 1e-5 "
            "per step over 110k steps; at 0.242 g/s, a third of the steady fuel, the noise "
            "alone breaks the mu tolerance). Dropped (no SB3 "
            "equivalent): gradient thresholds, noise decay. Chosen: the R-C reward (unknown "
            "for DDPG, card §6); learning_starts 20000 (uniformly random actions first) after "
            "two runs with 1000 kept RQ1 S1 at 0.75 and 0.05: their actor saturated at the start "
            "state (theta 0, MAF 0.75 g/s, seen only at t = 0) at the box's top, 1.66 g/s, "
            "where the tanh's gradient vanishes, and the mixture went rich at 0.3-0.4 s; with "
            "20000 random steps first the first command stays near 0.5 g/s. flush_denormal "
            "(Recipe). 100k steps (about 1900 episodes; MATLAB's 8000 are up to 2.4M steps) at "
            "about 175 steps/s wall on a loaded core: about 10 minutes."
        ),
    ),
    "afc-ppo": Recipe(
        system="afc",
        algo="ppo",
        steps=450_000,
        hyper=dict(
            learning_rate=1e-3,
            n_steps=32,
            batch_size=32,
            n_epochs=2,
            gamma=0.95,
            gae_lambda=0.95,
            clip_range=0.2,
            ent_coef=0.01,
            max_grad_norm=100.0,
            normalize_advantage=False,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[64, 128, 64, 64, 128, 64], vf=[64, 128, 64]),
            log_std_init=-2.0,
        ),
        env_options=_PG_ENV,
        obs_offset=PG_OBS_OFFSET,
        obs_scale=PG_OBS_SCALE,
        note=(
            "card: Gaussian actor, trunk 7-FC64-FC128-FC64-FC1, mean FC64-FC128-FC64-FC1-tanh-"
            "scale, std FC64-FC128-FC64-FC1-softplus; critic FC64-FC128-FC64-FC1 (ReLU); lr "
            "8e-3 / 8e-3, gradient threshold 100 / 100, experience horizon 32, mini-batch 32, "
            "2 epochs, gamma 0.95, GAE; stochastic exploitation; 8000 episodes of 300 steps. "
            "Carried over: the mean path's hidden widths pi [64, 128, 64, 64, 128, 64] "
            "without the trunk's 1-unit layer (MATLAB's is linear; SB3 puts the activation "
            "after every layer, and a ReLU on one unit fed raw, nearly constant observations "
            "can be dead from initialisation, freezing the policy), vf [64, 128, 64], ReLU, "
            "max_grad_norm 100, n_steps 32, batch 32, n_epochs 2, gamma; MATLAB defaults "
            "where the card is silent: GAE factor 0.95, clip 0.2, entropy weight 0.01, no "
            "advantage normalisation. No SB3 equivalent: the state-dependent std head (SB3's "
            "log-std is one parameter, initial std 1 g/s) and the mean's tanh-scale (SB3's "
            "mean is linear, clipped to [0.13, 1.66]); the exported policy is the mean, not "
            "MATLAB's sampled action. Chosen (as for afc-a2c, whose run with SB3's initial "
            "std of 1 g/s ended every episode at 3.1 s): log_std_init -2 (std 0.14 g/s) and "
            "scaled observations (PG_OBS_OFFSET / PG_OBS_SCALE); changed after a run with the "
            "card's lr 8e-3, whose log-std diverged to 731 g/s by 610k steps (Adam moves it by "
            "about the learning rate per step whatever the gradient threshold): lr 1e-3, with "
            "which episodes reach the full 300 steps by 125k steps. 450k steps (2237 "
            "episodes; MATLAB's 8000 are up to 2.4M steps), 4.5 minutes at 1680 steps/s on a "
            "loaded core: the full 1.8M-step run collapsed at about 650k steps (the std fell "
            "to 0.004 g/s and episodes back to 3.1 s), as afc-a2c's at 150k; the run's first "
            "450k steps (RQ1 MAE 0.0093) and first 170k (0.0100) both meet the bar."
        ),
    ),
    "afc-a2c": Recipe(
        system="afc",
        algo="a2c",
        steps=800_000,
        hyper=dict(
            learning_rate=1e-3,
            n_steps=10,
            gamma=0.95,
            gae_lambda=1.0,
            ent_coef=0.1,
            max_grad_norm=1.0,
            use_rms_prop=False,
        ),
        policy=dict(
            activation="relu",
            net_arch=dict(pi=[300, 400, 300, 512], vf=[300, 400, 400]),
            log_std_init=-2.0,
        ),
        env_options=_PG_ENV,
        obs_offset=PG_OBS_OFFSET,
        obs_scale=PG_OBS_SCALE,
        note=(
            "card: Gaussian actor, trunk 7-FC300-FC400-FC1, mean FC300-FC512-FC1-tanh-scale, "
            "std FC300-FC400-FC1-softplus; critic FC300-FC400-FC400-FC1 (ReLU); lr 1e-3 / "
            "1e-3, gradient threshold critic 1 / actor 10, n-step 10, gamma 0.95, entropy "
            "weight 0.1, Ts 0.01 s in the script; stochastic exploitation; 8000 episodes. "
            "Carried over: the mean path's widths pi [300, 400, 300, 512] (the trunk's 1-unit "
            "layer dropped as for afc-ppo), vf [300, 400, 400], ReLU, lr 1e-3, n_steps 10 with "
            "gae_lambda 1 (plain n-step returns), gamma, ent_coef 0.1, Adam (MATLAB's "
            "optimiser; SB3's default is RMSprop), max_grad_norm 1 (one clip for both; the "
            "stricter). No SB3 equivalent: separate optimisers (SB3's vf_coef 0.5), the std "
            "head and the tanh-scale (see afc-ppo). Chosen: Ts 0.1 s (module docstring); "
            "after a 176k-step run with SB3's initial std 1 g/s (log-std 0) and raw "
            "observations ended every episode at the tolerance at 3.1 s: log_std_init -2 (std "
            "0.14 g/s, a third of the steady fuel) and scaled observations (PG_OBS_OFFSET / "
            "PG_OBS_SCALE; MATLAB's are raw). 800k steps (2667 full episodes) at 780 steps/s "
            "measured (CPU time, one core; wall on the loaded shared machine about 630): about "
            "17 minutes."
        ),
    ),
}
