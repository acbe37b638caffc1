"""The LR (land a rocket) DRL environment of the reference card §6, on the closed loop's own
functions: the plant :func:`~stlfalsify.systems.lr_planner.rk4_interval`, the observation
:func:`~stlfalsify.systems.lr.observe` and the cached planner
:func:`~stlfalsify.systems.lr.solve_plan` (those of ``lr-t`` and ``lr-ddpg``).

* **Step** (``ts = agent_ts`` = 0.2 s): the action, the thrusts ``(u1, u2)`` (N), is applied
  directly to the plant (no saturation block; the action box is the actor's tanh range) for
  ``agent_ts / Ts`` grid samples of the plant's RK4 (``substeps`` per sample); the reference is
  the plan's point at the grid index (the last one held).
* **Observation** (14,), float32, unbounded, no normalisation: ``x_ref, y_ref, theta_ref``,
  the signed errors ``x - x_ref, y - y_ref, theta - theta_ref``, the velocities ``dx, dy,
  dtheta``, the previous action ``u1, u2`` (0 at reset, the Unit Delay's IC) and the planned
  velocities ``dx_ref, dy_ref, dtheta_ref``.
* **Action**: ``Box([0, 0], [8, 8])`` N (the card's actor: tanh, then ``4 (.) + 4``).
* **Reward** (card §6, :func:`reward`) on the absolute errors of all six states against the
  plan after the action (at the next sample), at most 5 per step; no termination penalty.
* **Termination**: none by default (``isTerminate = 0`` in the training script, the RQ1 and
  the RQ2 models, card §6: every episode runs 15 s); ``terminate=True`` gives the model's
  ungated ``isdone`` (``e_x > 10``, ``e_y > 10``, ``e_theta > 5``, ``|x| > 100``, ``y > 120``
  or ``y < 0``). Episode ``horizon`` 15 s = 75 steps, then truncation.
* **Reset**: the training script's single start ``[-10, 60, 0, 0, 0, 0]`` (``xpos0``; its
  randomising reset function is commented out, card §2), the plan re-solved (cached) for it;
  ``random_start=True`` draws ``xpos0 ~ U[xpos0_min, xpos0_max]`` (the falsification range of
  :class:`~stlfalsify.systems.lr.LRParams`, [-5, 5]) instead. Reset option (for evaluation):
  ``xpos0`` (m). ``info["xpos0"]`` is the start used. A start whose plan does not converge
  raises ``ValueError``.

Deviations from MATLAB: the training model ``RocketLander_RL_test`` is not in the artifact;
the interface is ``LR_RL.slx``'s (card §6), which RQ1/RQ2 use. The plan is the package's SCP
planner (:mod:`stlfalsify.systems.lr_planner`), not fmincon's local optimum, so the
reference the agent tracks differs from MATLAB's (as for ``lr-t``). The reward is read after
the action, as the RL Agent block receives it with the next observation. The observation is
float32 (gymnasium's Box); the environment integrates in float64.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from stlfalsify.rl.recipes import Recipe
from stlfalsify.systems.lr import N_OBS, LRParams, observe, solve_plan
from stlfalsify.systems.lr_planner import PLAN_CONVERGED, rk4_interval

#: The DDPG agent's fixed observation scaling ``(o - offset) / scale`` (``Recipe.obs_offset``
#: / ``obs_scale``) of ``[x_ref, y_ref, theta_ref, e_x, e_y, e_theta, dx, dy, dtheta, u1,
#: u2, dx_ref, dy_ref, dtheta_ref]`` (m, rad, m/s, rad/s, N): about the centre and
#: half-range of the plans from x(0) in [-10, 5] (x_ref 0..+-10, y_ref 60..10, dy_ref
#: -7.5..0, angles within 0.1 rad, thrusts 3..7 N of [0, 8]).
OBS_OFFSET = (-2.5, 35.0, 0.0, 0.0, 0.0, 0.0, 0.0, -3.75, 0.0, 4.0, 4.0, 0.0, -3.75, 0.0)
OBS_SCALE = (5.0, 25.0, 0.1, 1.0, 1.0, 0.1, 2.0, 4.0, 0.1, 4.0, 4.0, 2.0, 4.0, 0.1)

#: The training script's start ``x(0)`` (m).
TRAINING_XPOS0 = -10.0


def reward(errors: NDArray[np.float64]) -> float:
    """The card's reward for the absolute errors ``errors`` = ``(e_x, e_y, e_theta, e_dx,
    e_dy, e_dtheta)`` of the state against the plan (m, m, rad, m/s, m/s, rad/s)."""
    ex, ey, eth, edx, edy, edth = (float(e) for e in errors)
    r = np.exp(-ex / 3.0) + np.exp(-ey / 3.0) + 0.2 * np.exp(-eth)
    r += 0.1 * (np.exp(-edx / 3.0) + np.exp(-edy / 3.0) + np.exp(-edth))
    r += float(ex < 3.0) + float(ey < 3.0) + 0.5 * float(eth < 0.5)
    return float(r - 10.0 * float(ex > 10.0) - 10.0 * float(ey > 10.0))


class RocketLandingEnv(gym.Env):
    """The planar rocket under an agent's thrusts, tracking the plan (see the module
    docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        params: LRParams | None = None,
        *,
        horizon: float = 15.0,
        xpos0: float = TRAINING_XPOS0,
        random_start: bool = False,
        terminate: bool = False,
    ) -> None:
        self.params = p = params or LRParams()
        self.ts = p.agent_ts  # s, the agent sample time
        self._every = p.agent_every()
        self.max_steps = round(horizon / self.ts)
        self.xpos0, self.random_start, self.terminate = float(xpos0), random_start, terminate
        self._model = p.model()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(N_OBS,), dtype=np.float32)
        self.action_space = gym.spaces.Box(
            np.float32(p.u_min), np.float32(p.u_max), shape=(2,), dtype=np.float32
        )
        self._x = np.zeros(6)
        self._u = np.zeros(2)
        self._obs = np.zeros(N_OBS)
        self._plan = np.zeros((1, 6))
        self._k = self._steps = 0

    def _reference(self) -> NDArray[np.float64]:
        """The planned state at the current grid index (the last point held)."""
        return self._plan[min(self._k, self._plan.shape[0] - 1)]

    def _observation(self) -> NDArray[np.float32]:
        observe(self._x, self._reference(), self._u, self._obs)
        return self._obs.astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        p = self.params
        if "xpos0" in options:
            xpos0 = float(options["xpos0"])
        elif self.random_start:
            xpos0 = float(self.np_random.uniform(p.xpos0_min, p.xpos0_max))
        else:
            xpos0 = self.xpos0
        plan_x, _, status, _ = solve_plan(p, xpos0)
        if status != PLAN_CONVERGED:
            raise ValueError(f"lr: the plan from xpos0 = {xpos0} did not converge")
        self._plan = plan_x
        self._x = p.initial_state(xpos0)
        self._u = np.zeros(2)
        self._k = self._steps = 0
        return self._observation(), {"xpos0": xpos0}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        p = self.params
        u = np.clip(np.asarray(action, dtype=np.float64).ravel(), p.u_min, p.u_max)
        self._u = u
        for _ in range(self._every):
            self._x = rk4_interval(self._x, u[0], u[1], self._model, p.Ts, p.substeps)
            self._k += 1
        self._steps += 1
        obs = self._observation()
        errors = np.abs(self._x - self._reference())
        terminated = self.terminate and bool(
            errors[0] > 10.0
            or errors[1] > 10.0
            or errors[2] > 5.0
            or abs(self._x[0]) > 100.0
            or not 0.0 <= self._x[1] <= 120.0
        )
        truncated = self._steps >= self.max_steps
        return obs, reward(errors), terminated, truncated, {}


#: The environment class of this system (found by :mod:`stlfalsify.rl.envs`).
ENV = RocketLandingEnv

#: The paper's agent on this environment (card §6).
RECIPES: dict[str, Recipe] = {
    "lr-ddpg": Recipe(
        system="lr",
        algo="ddpg",
        steps=400_000,
        hyper=dict(
            learning_rate=1e-4,
            gamma=0.99,
            tau=1e-3,
            batch_size=64,
            buffer_size=1_000_000,
            learning_starts=1000,
            n_steps=20,
        ),
        policy=dict(
            activation="relu", net_arch=dict(pi=[64, 32, 16], qf=[64, 32, 16]), weight_decay=1e-4
        ),
        noise=("ou", 0.075),
        env_options=dict(random_start=True),
        obs_offset=OBS_OFFSET,
        obs_scale=OBS_SCALE,
        flush_denormal=True,
        note=(
            "card: actor 14-FC64-FC32-FC16-FC2-tanh-(x4+4), critic s-FC64-FC32 (+ a-FC32), add, "
            "FC16, FC1, ReLU; lr 1e-4 / 1e-3, grad-clip 1, L2 1e-4 both, tau 1e-3, gamma 0.99, "
            "buffer 1e6, batch 64, n-step 20, exploration MW default (OU, sigma 0.3 N, mean "
            "attraction 0.15 = SB3's theta), 80000 episodes of 75 steps (6M steps) from the "
            "single start x = -10. Carried over: sizes (qf [64, 32, 16]: the state path, then "
            "the joint FC16), ReLU, lr 1e-4 (the actor's), L2 1e-4 (weight_decay), gamma, "
            "buffer, batch, n_steps 20, OU sigma 0.3 N = 0.075 normalised (half range 4 N) at "
            "dt 0.2 s, tau 1e-3 (a run with tau 5e-3, chosen first for the short budget, "
            "diverged after 25k steps: RQ1 MAE 737 m at 150k). Dropped: grad-clip. Chosen: "
            "learning_starts 1000, flush_denormal; changed after a run on the card's fixed "
            "start x = -10 with "
            "raw observations, whose actor saturated (both thrusts at 8 N, then 0 / 8 N: "
            "the rocket turned over; RQ1 MAE 112 m at 170k steps): scaled observations "
            "(OBS_OFFSET / OBS_SCALE; MATLAB's are raw) and random starts (random_start=True, "
            "x(0) ~ U[-5, 5], the RQ1 and RQ2 range; the script's randomising reset is "
            "commented out, and x = -10 lies outside the range the agent is tested on). 400k steps "
            "(5333 episodes): 352 steps/s CPU time on one core (2000 learning steps timed "
            "after learning_starts; the 3000-step CLI run gave 217/s wall on the loaded shared "
            "cores), about 19 minutes."
        ),
    ),
}
