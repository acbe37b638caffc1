"""The SC (steam condenser) DRL environment of the reference card §6, on ``sc.advance``.

* **Observation** (5,), float32, unnormalised as in the model: ``[Tw, Fa, Q, Pm, e]``
  (°C, kg/s, kW, kPa, kPa) with the signed error ``e = Pm - P_ref``
  (:func:`stlfalsify.systems.sc.observe`); bounds ``-inf`` to ``inf``.
* **Action**: the offset ``u`` (kg/s) added to the nominal cooling flow ``F_cw``, through the
  model's Saturation ``[-1200, 500]`` and the actuator limit ``clip(F_cw + u, 0, 200)``, held
  for the agent's sample time (0.1 s).

  - continuous (default; DDPG): the card's action is unbounded, a tanh-squashed SB3 actor
    needs a box; the box is the *effective* range ``[f_min - F_cw, f_max - F_cw]`` =
    ``[-107.888, 92.112]``: every action of the unbounded MATLAB agent maps, after the two
    saturations, to one in this box with the same command, so nothing reachable is lost
    and no two box actions give the same command;
  - ``u_box=(low, high)``: a narrower continuous box (kg/s), for the DDPG recipe. On the
    effective box the reward's optimum is to crash (``u`` near -107.9 drives ``|e|`` past
    100 within 3.6 s, an episode return of about -32, while every surviving policy earns
    -100 or less: the reward has no termination penalty); MATLAB's actor starts at
    ``u = 0`` with 0.3 kg/s exploration and never reaches that region, SB3's tanh actor
    starts at the box centre -7.9 kg/s with noise in proportion to the box and found it.
    On ``(-10, 10)`` the crash is out of reach (``u = -10`` still gives ``|e| > 1`` after
    35 s, a return near -340), but the actor drifted into the box's low end and stayed
    there (the critic sees about 7 steps ahead at gamma 0.85, the pressure answers over
    seconds). The recipe's ``(3.5, 4.5)`` is centred on the PPO/A2C action set (the card's
    ``3.99260 : 1e-5 : 3.99284``, widened 4000 times): every constant in it survives the
    episode, so a saturated actor is still a controller;
  - ``discrete=True`` (PPO, A2C): ``Discrete(25)`` over the card's action set
    ``3.99260 : 1e-5 : 3.99284`` kg/s (``action_table``, 25 x 1).

* **Reward** ``-tanh(|e|)`` (the model's active reward; the commented-out time-dependent
  variants are not used), from the state after the action; **termination**
  ``|e| > 100`` or ``(|e| > 1 and t > 35 s)``, ``t`` the time of that state; episode
  ``horizon`` = 40 s at 0.1 s (400 steps, then truncation), as in the training scripts.
* **Reset**: the plant starts at the model's equilibrium (``P = Pm = 90`` kPa, ``Tw = 80`` °C,
  ``Fa = F_cw``), as the training model does (its reset only re-seeds the input); the steam
  flow ``Fs`` is redrawn each episode, ``U[fs_min, fs_max]`` = ``U[3.99, 4.01]`` every 5 s
  (``fs_period``) and held. The set-point steps 90 -> 87 kPa at 2 s (:class:`SCParams`).
  Reset option (for evaluation): ``fs`` gives the steam flow per grid step (kg/s, the last
  value held).
* **Input path**: the training model is not shipped (card §6); the RQ1 models delay the
  random ``Fs`` by one 5 s sample with ``Fs = 0`` first (card §2), the RQ2 model (the one the
  falsifiers run) does not. The default follows RQ2, no delay (``SCParams.input_delay = 0``);
  pass ``params=SCParams(input_delay=5.0)`` for the RQ1 path.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.sc import (
    N_OBS,
    N_PLANT,
    X_PM,
    SCParams,
    advance,
    cooling_command,
    initial_state,
    observe,
    plant_array,
    setpoint,
)

#: The DDPG agent's fixed observation scaling ``(o - offset) / scale`` of ``[Tw, Fa, Q, Pm,
#: e]`` (``Recipe.obs_offset`` / ``obs_scale``): about the mean and spread under random
#: offsets in [-5, 10] kg/s (Q is about 9000 kW and varies by tens, Tw by tenths of a degree;
#: raw, the first layer sees Q alone).
OBS_OFFSET = (79.7, 110.0, 9075.0, 88.5, 0.0)
OBS_SCALE = (0.2, 2.0, 40.0, 0.5, 0.5)

#: The PPO/A2C agents' discrete action set (kg/s offsets on F_cw): 3.99260 : 1e-5 : 3.99284.
DISCRETE_ACTIONS = 3.99260 + 1e-5 * np.arange(25)


class SteamCondenserEnv(gym.Env):
    """The steam condenser under an agent's cooling-flow offset (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: SCParams | None = None,
        *,
        horizon: float = 40.0,
        discrete: bool = False,
        fs_period: float = 5.0,
        u_box: tuple[float, float] | None = None,
    ) -> None:
        p = self.params = params or SCParams()
        low, high = u_box if u_box is not None else (p.f_min - p.f_cw, p.f_max - p.f_cw)
        if not low < high:
            raise ValueError(f"sc: u_box needs low < high, got {u_box}")
        self.ts = p.agent_ts
        self._every = round(p.agent_ts / p.dt)
        self.max_steps = round(horizon / self.ts)
        self._n_grid = self.max_steps * self._every + 1
        self._fs_every = max(round(fs_period / p.dt), 1)
        self._delay = round(p.input_delay / p.dt)
        self._plant = plant_array(p)
        self._p_ref = setpoint(p, np.arange(self._n_grid) * p.dt)
        self._stages = np.empty((5, N_PLANT))
        self._obs = np.empty(N_OBS)
        self.observation_space = gym.spaces.Box(
            low=np.float32(-np.inf), high=np.float32(np.inf), shape=(N_OBS,), dtype=np.float32
        )
        self.action_table: NDArray[np.float64] | None
        if discrete:
            self.action_table = DISCRETE_ACTIONS[:, None].copy()
            self.action_space = gym.spaces.Discrete(DISCRETE_ACTIONS.size)
        else:
            self.action_table = None
            self.action_space = gym.spaces.Box(
                low=np.float32(low),
                high=np.float32(high),
                shape=(1,),
                dtype=np.float32,
            )
        self._x = initial_state(p)[:N_PLANT].copy()
        self._k = 0  # grid index of the current state
        self._fs = np.zeros(1)

    def _steam(self, k: int) -> float:
        """The steam flow (kg/s) the plant sees on grid interval ``k`` (after the delay)."""
        if k < self._delay:
            return 0.0
        return float(self._fs[min(k - self._delay, self._fs.size - 1)])

    def _observation(self) -> NDArray[np.float32]:
        observe(self._x, self._p_ref[self._k], self._plant, self._obs)
        return self._obs.astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        p = self.params
        if "fs" in options:
            self._fs = np.asarray(options["fs"], dtype=np.float64).ravel()
        else:
            levels = self.np_random.uniform(p.fs_min, p.fs_max, self._n_grid // self._fs_every + 1)
            self._fs = np.repeat(levels, self._fs_every)[: self._n_grid]
        self._x = initial_state(p)[:N_PLANT].copy()
        self._k = 0
        return self._observation(), {}

    def offset(self, action: Any) -> float:
        """The offset ``u`` (kg/s) of ``action``, after the model's Saturation block."""
        p = self.params
        if self.action_table is not None:
            u = float(self.action_table[int(action), 0])
        else:
            u = float(np.clip(np.asarray(action).ravel()[0], *self._box()))
        return min(max(u, p.agent_u_min), p.agent_u_max)

    def _box(self) -> tuple[float, float]:
        return float(self.action_space.low[0]), float(self.action_space.high[0])

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        f_cmd = cooling_command(self.offset(action), self._plant)
        for _ in range(self._every):
            advance(
                self._x, self._steam(self._k), f_cmd, p.dt, p.substeps, self._plant, self._stages
            )
            self._k += 1
        obs = self._observation()
        e = abs(self._x[X_PM] - self._p_ref[self._k])
        t = self._k * p.dt
        terminated = bool(e > 100.0 or (e > 1.0 and t > 35.0 + 1e-9))
        truncated = self._k >= self.max_steps * self._every
        return obs, -float(np.tanh(e)), terminated, truncated, {}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = SteamCondenserEnv

_NETS_PG = [256, 128, 64]  # PPO / A2C actor and critic trunks

#: The paper's agents on this environment.
RECIPES: dict[str, Recipe] = {
    "sc-ddpg": Recipe(
        system="sc",
        algo="ddpg",
        steps=400_000,
        hyper=dict(
            learning_rate=1e-4,
            gamma=0.85,
            tau=1e-3,
            batch_size=64,
            buffer_size=1_000_000,
            learning_starts=1000,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=[64, 32], qf=[64, 32])),
        noise=("ou", 0.3),
        env_options=dict(u_box=(3.5, 4.5)),
        obs_offset=OBS_OFFSET,
        obs_scale=OBS_SCALE,
        note=(
            "card: actor 64-ReLU-32-ReLU-1-tanh-FC(1) (unbounded), critic obs 64-ReLU-32 + "
            "action 32, add-ReLU-1; lr critic 1e-3 / actor 1e-4, gradient threshold 1 / 1, "
            "tau 1e-3, gamma 0.85, batch 64, buffer 1e6, MATLAB's default OU noise (sigma 0.3 "
            "kg/s, mean attraction 0.15); 5000 episodes of 400 steps. Carried over: ReLU "
            "64-32 actor (SB3's tanh + rescale to the box [3.5, 4.5] kg/s replaces the learnt "
            "FC(1) scale; on the effective box [-107.9, 92.1] a 320k-step run learnt to crash "
            "at once, the reward's optimum, and on [-10, 10] a 144k-step run sat at -10, see "
            "the module docstring), critic 64-32 on the concatenated state and action, tau, "
            "gamma, batch, buffer; lr 1e-4 (the actor's, one rate in SB3). Changed: OU sigma "
            "0.15 kg/s = 0.3 of the box's half range 0.5 kg/s (MATLAB's 0.3 kg/s would be 0.6 "
            "of it), and the observations scaled (OBS_OFFSET / OBS_SCALE; MATLAB's are "
            "raw). No SB3 equivalent: the "
            "gradient thresholds and the OU sample time (SB3's dt 0.01 makes the noise ten "
            "times slower-varying than MATLAB's at Ts = 0.1; same stationary spread). Chosen: "
            "learning_starts 1000; 400k steps (a fifth of MATLAB's 2e6), at 378 steps/s "
            "measured (CPU time, one core; wall time on the loaded shared machine about 140 "
            "steps/s) about 18 minutes."
        ),
    ),
    "sc-ppo": Recipe(
        system="sc",
        algo="ppo",
        steps=2_000_000,
        hyper=dict(
            learning_rate=8e-3,
            n_steps=512,
            batch_size=256,
            n_epochs=1,
            gamma=0.5,
            gae_lambda=0.95,
            clip_range=0.2,
            ent_coef=0.01,
            max_grad_norm=1.0,
            normalize_advantage=False,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=_NETS_PG, vf=_NETS_PG)),
        env_options=dict(discrete=True),
        note=(
            "card: discrete actions 3.99260:1e-5:3.99284, actor softmax 256-128-64-25, "
            "critic 256-128-64-1 (ReLU), lr 8e-3 / 8e-3, gradient threshold critic 1 / actor "
            "100, experience horizon 512, mini-batch 256, 1 epoch, gamma 0.5, GAE, stochastic "
            "policy; 5000 episodes of 400 steps. Carried over: the action set (Discrete(25) + "
            "action_table), networks, lr, n_steps 512, batch 256, n_epochs 1, gamma; MATLAB "
            "defaults for what the card leaves open: GAE factor 0.95, clip 0.2, entropy weight "
            "0.01, no advantage normalisation. One gradient clip in SB3 for actor and critic "
            "together: max_grad_norm 1 (the stricter, as the lr rule takes the stable choice). "
            "The exported policy is the argmax (MATLAB's agent samples its softmax; the 25 "
            "actions differ by at most 0.00024 kg/s, card §6). 2e6 steps = MATLAB's 5000 "
            "episodes, at 2180 steps/s measured (CPU time, one core; wall on the loaded "
            "shared machine about 1200) about 15 minutes."
        ),
    ),
    "sc-a2c": Recipe(
        system="sc",
        algo="a2c",
        steps=2_000_000,
        hyper=dict(
            learning_rate=8e-3,
            n_steps=128,
            gamma=0.95,
            gae_lambda=1.0,
            ent_coef=0.0,
            max_grad_norm=1.0,
            use_rms_prop=False,
        ),
        policy=dict(activation="relu", net_arch=dict(pi=_NETS_PG, vf=_NETS_PG)),
        env_options=dict(discrete=True),
        note=(
            "card: the PPO action set and networks, lr 8e-3 / 8e-3, gradient threshold 1 / 1, "
            "n-step 128, gamma 0.95, entropy weight 0, stochastic policy; 5000 episodes of 400 "
            "steps. Carried over: action set, networks, lr, n_steps 128, gamma, ent_coef 0, "
            "max_grad_norm 1, Adam (MATLAB's optimiser; SB3's default is RMSprop), plain "
            "n-step returns (gae_lambda 1). No SB3 equivalent: separate actor and critic "
            "optimisers (SB3's vf_coef 0.5 weighs the critic loss). Exported as the argmax. "
            "2e6 steps = MATLAB's 5000 episodes, at 2140 steps/s measured (CPU time, one "
            "core; wall on the loaded shared machine about 1100) about 16 minutes."
        ),
    ),
}
