"""Export a trained Stable-Baselines3 policy as the package's numpy weights.

The exported network is the policy's *deterministic* action, exactly what
``model.predict(obs, deterministic=True)`` returns:

* DDPG / TD3: the actor ``mu`` (ending in tanh), then SB3's ``unscale_action`` to the box;
* SAC: ``latent_pi`` and ``mu``, the tanh squash, then ``unscale_action``;
* PPO / A2C, continuous actions: ``mlp_extractor.policy_net`` and ``action_net`` (the
  Gaussian mean), clipped to the box; discrete actions: the argmax of the logits, mapped to
  physical actions through the environment's ``action_table``.

The check set stored with the weights: 1000 observations from deterministic roll-outs in the
environment, each perturbed by Gaussian noise of the visited spread per coordinate (so the
network is checked on and around the states it meets), and torch's actions for them.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

from stlfalsify.systems.controllers.mlp import (
    LINEAR,
    MLP,
    POST_ARGMAX,
    POST_CLIP,
    POST_UNSCALE,
    RELU,
    TANH,
    make_mlp,
)

_ACTIVATIONS = {torch.nn.ReLU: RELU, torch.nn.Tanh: TANH}


def _layers(modules: list[torch.nn.Module]) -> tuple[list[tuple[Any, Any]], list[int]]:
    """``(W, b)`` pairs and activation codes of a chain of Linear and activation modules."""
    layers: list[tuple[Any, Any]] = []
    acts: list[int] = []
    for mod in modules:
        if isinstance(mod, torch.nn.Linear):
            w = mod.weight.detach().cpu().double().numpy()
            b = mod.bias.detach().cpu().double().numpy()
            layers.append((w, b))
            acts.append(LINEAR)
        elif type(mod) in _ACTIVATIONS and layers and acts[-1] == LINEAR:
            acts[-1] = _ACTIVATIONS[type(mod)]
        elif not isinstance(mod, torch.nn.Flatten):
            raise TypeError(f"cannot export a {type(mod).__name__} layer")
    return layers, acts


def policy_to_mlp(model: BaseAlgorithm, action_table: NDArray[np.float64] | None = None) -> MLP:
    """The deterministic policy of ``model`` as an :class:`MLP` (see the module docstring).

    ``action_table`` (``k x n_act``) maps a discrete action index to the physical action;
    required for a ``Discrete`` action space.
    """
    space = model.action_space
    if isinstance(model, (DDPG, TD3)):
        layers, acts = _layers(list(model.actor.mu))
        return make_mlp(layers, acts, low=space.low, high=space.high, post=POST_UNSCALE)
    if isinstance(model, SAC):
        layers, acts = _layers([*model.actor.latent_pi, model.actor.mu, torch.nn.Tanh()])
        return make_mlp(layers, acts, low=space.low, high=space.high, post=POST_UNSCALE)
    modules = [*model.policy.mlp_extractor.policy_net, model.policy.action_net]
    layers, acts = _layers(modules)
    if isinstance(space, spaces.Discrete):
        if action_table is None:
            raise ValueError("a discrete policy needs the environment's action_table")
        table = np.asarray(action_table, dtype=np.float64)
        return make_mlp(
            layers,
            acts,
            low=table.min(axis=0),
            high=table.max(axis=0),
            post=POST_ARGMAX,
            table=table,
        )
    return make_mlp(layers, acts, low=space.low, high=space.high, post=POST_CLIP)


def check_observations(
    model: BaseAlgorithm, env: Any, n: int = 1000, seed: int = 0
) -> NDArray[np.float64]:
    """``n`` observations from deterministic roll-outs of ``model`` in ``env``, perturbed by
    Gaussian noise of the visited standard deviation per coordinate (shape ``(n, n_obs)``)."""
    rng = np.random.default_rng(seed)
    visited = []
    obs, _ = env.reset(seed=seed)
    while len(visited) < n:
        visited.append(np.asarray(obs, dtype=np.float64))
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    visited = np.array(visited)
    spread = visited.std(axis=0) + 1e-3
    noisy = visited + rng.standard_normal(visited.shape) * spread
    low, high = env.observation_space.low, env.observation_space.high
    return np.clip(noisy, np.maximum(low, -1e30), np.minimum(high, 1e30))


def _torch_chain(modules: list[torch.nn.Module], obs: NDArray[np.float64]) -> NDArray[np.float64]:
    """The modules applied in sequence to ``obs`` in float64 (copies; the model is untouched)."""
    x = torch.as_tensor(obs, dtype=torch.float64)
    with torch.no_grad():
        for mod in modules:
            x = copy.deepcopy(mod).double()(x)
    return x.numpy()


def torch_actions(
    model: BaseAlgorithm,
    obs: NDArray[np.float64],
    action_table: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The deterministic actions of ``model``'s torch modules for ``obs`` ``(N, n_obs)``, in
    float64, as physical actions ``(N, n_act)``.

    torch's float32 ``model.predict`` rounds to about 1e-7 of the action range, too coarse
    for a 1e-5 comparison of wide action boxes; so the reference runs the same torch modules
    in double precision, and SB3's own ``unscale_action`` / clipping / argmax. It is checked
    against ``model.predict(obs, deterministic=True)`` (to 1e-4 of the action range, or of 1)
    and raises ``RuntimeError`` if they disagree.
    """
    obs = np.asarray(obs, dtype=np.float64)
    space = model.action_space
    if isinstance(model, (DDPG, TD3)):
        actions = model.policy.unscale_action(_torch_chain(list(model.actor.mu), obs))
    elif isinstance(model, SAC):
        chain = [*model.actor.latent_pi, model.actor.mu, torch.nn.Tanh()]
        actions = model.policy.unscale_action(_torch_chain(chain, obs))
    else:
        logits = _torch_chain(
            [*model.policy.mlp_extractor.policy_net, model.policy.action_net], obs
        )
        if isinstance(space, spaces.Discrete):
            if action_table is None:
                raise ValueError("a discrete policy needs the environment's action_table")
            index = logits.argmax(axis=1)
        else:
            actions = np.clip(logits, space.low, space.high)
    predicted, _ = model.predict(obs.astype(np.float32), deterministic=True)
    if isinstance(space, spaces.Discrete):
        if np.mean(np.asarray(predicted) != index) > 0.01:  # float32 ties may flip a few
            raise RuntimeError("float64 and float32 torch policies disagree on the argmax")
        return np.asarray(action_table, dtype=np.float64)[index]
    scale = np.maximum(np.asarray(space.high, float) - np.asarray(space.low, float), 1.0)
    if np.max(np.abs(np.asarray(predicted).reshape(actions.shape) - actions) / scale) > 1e-4:
        raise RuntimeError("float64 and float32 torch policies disagree")
    return actions
