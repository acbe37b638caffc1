"""Training recipes: per agent id, the environment, the Stable-Baselines3 algorithm and the
hyper-parameters carried over from the reference card's §6 (MATLAB Reinforcement Learning
Toolbox options). Each environment module (:mod:`stlfalsify.rl.envs`) defines the
``RECIPES`` of its system's agents next to the environment they train on.

What carries over and what does not (every recipe):

* network sizes and hidden activations (``policy_kwargs``). SB3's actor for DDPG/TD3/SAC
  always ends in tanh and rescales to the action box, so MATLAB's unbounded linear outputs
  become a bounded box (each environment documents it); SB3's critic concatenates state and
  action at the input instead of MATLAB's separate state and action paths joined by an
  addition layer — the recipe keeps the widths of the state path. One activation function
  serves actor and critic;
* learning rate: SB3 has one rate for actor and critic; the recipe uses the actor's where
  they differ (the slower one, the stable choice) unless its note says otherwise;
* discount, target smoothing (``tau``), mini-batch, buffer length, n-step (``n_steps`` for
  PPO/A2C) and the exploration noise standard deviation: carried over; SB3 adds the noise to
  the action *normalised to [-1, 1]*, so MATLAB's sigma (in action units) is divided by half
  the action range;
* ``NumStepsToLookAhead`` (n-step returns): SB3's ``n_steps`` of the off-policy algorithms;
* gradient threshold (clipping): PPO/A2C's ``max_grad_norm``; DDPG/TD3/SAC have none in SB3;
  L2 regularisation: the optimiser's ``weight_decay``; exploration-noise decay: no SB3
  equivalent (dropped);
* episode counts: replaced by a step budget sized to about 20 minutes of training on one CPU
  core (``steps``), see each note. The budget is often 10x smaller than MATLAB's episode
  count implies; a recipe may then raise the learning rate or ``tau`` and says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stlfalsify.errors import UnknownNameError

#: The SB3 algorithms, by CLI name.
ALGORITHMS = ("ddpg", "td3", "sac", "ppo", "a2c")


@dataclass(frozen=True)
class Recipe:
    """How to train one agent.

    ``system``: the environment name (:func:`stlfalsify.rl.envs.make_env`); ``algo``: one of
    :data:`ALGORITHMS`; ``steps``: default training steps; ``hyper``: SB3 constructor
    keyword arguments (besides ``policy`` and ``env``); ``policy``: ``policy_kwargs`` in a
    serialisable form (``activation`` ``"relu"``/``"tanh"``, ``net_arch``, optional
    ``weight_decay``); ``noise``: ``(kind, sigma)`` with ``kind`` ``"ou"`` or ``"normal"`` and
    ``sigma`` in normalised action units (one value, or one per action), or ``None``;
    ``env_options``: keyword arguments of the environment; ``stop_reward``: MATLAB's
    ``StopTrainingCriteria = "AverageReward"``: training ends early once the mean reward of
    the last ``stop_window`` training episodes (MATLAB's ``ScoreAveragingWindowLength``)
    reaches it (``None``: train all ``steps``);
    ``obs_offset``, ``obs_scale``: a fixed affine observation scaling ``(o - offset) / scale``
    in front of the networks (exported with them; ``None``: raw observations, MATLAB's
    ``Normalization = "none"``) — for agents whose training diverges without MATLAB's
    gradient clipping on raw observations of very different magnitudes;
    ``flush_denormal``: train with ``torch.set_flush_denormal(True)`` (subnormal floats in
    the networks computed as zero). Weight decay drives many weights towards zero, and CPU
    arithmetic on subnormals is slow: the 64-128-256-64 DDPG networks of APV ran at 47
    gradient steps per second from a 30 000-step checkpoint, 220 with flushing. Off for the
    agents trained before it existed, so that their sidecar commands stay bit-reproducible;
    ``switch_env``: ``(step, {attribute: value})``, a curriculum: from training step ``step``
    on, the environment's attributes are set to those values (``(60_000, {"terminate":
    True})`` turns APV's early termination on after a phase without it); ``None``: the
    environment stays as built;
    ``note``: what was carried over and what was chosen.
    """

    system: str
    algo: str
    steps: int
    hyper: dict[str, Any] = field(default_factory=dict)
    policy: dict[str, Any] = field(default_factory=dict)
    noise: tuple[str, float | tuple[float, ...]] | None = None
    env_options: dict[str, Any] = field(default_factory=dict)
    stop_reward: float | None = None
    stop_window: int = 20
    obs_offset: tuple[float, ...] | None = None
    obs_scale: tuple[float, ...] | None = None
    flush_denormal: bool = False
    switch_env: tuple[int, dict[str, Any]] | None = None
    note: str = ""


def all_recipes() -> dict[str, Recipe]:
    """Every agent's recipe, by agent id: the ``RECIPES`` of each environment module."""
    from stlfalsify.rl.envs import ENVIRONMENT_MODULES

    recipes: dict[str, Recipe] = {}
    for module in ENVIRONMENT_MODULES.values():
        recipes.update(module.RECIPES)
    return recipes


def get_recipe(agent_id: str) -> Recipe:
    """The recipe of ``agent_id`` (``"<system>-<algo>"``)."""
    recipes = all_recipes()
    if agent_id not in recipes:
        raise UnknownNameError("agent", agent_id, recipes)
    return recipes[agent_id]
