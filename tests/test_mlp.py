"""The compiled MLP policy against a plain numpy forward pass, and the agent file format."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.errors import UnknownNameError
from stlfalsify.systems.agents import load_agent, read_agent, save_agent
from stlfalsify.systems.controllers.mlp import (
    LINEAR,
    POST_ARGMAX,
    POST_CLIP,
    POST_NONE,
    POST_UNSCALE,
    RELU,
    TANH,
    make_mlp,
    mlp_act_batch,
)

RNG = np.random.default_rng(7)
ACT = {LINEAR: lambda x: x, RELU: lambda x: np.maximum(x, 0.0), TANH: np.tanh}


def layers_of(dims):
    return [
        (RNG.normal(size=(o, i)), RNG.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]


def numpy_forward(layers, acts, obs):
    x = obs
    for (w, b), a in zip(layers, acts, strict=True):
        x = ACT[a](x @ w.T + b)
    return x


@pytest.mark.parametrize("dims", [(3, 3, 1), (14, 64, 32, 16, 2), (5, 64, 128, 256, 64, 2), (4, 2)])
def test_unscaled_tanh_policy_matches_numpy(dims):
    layers = layers_of(dims)
    acts = [RELU] * (len(layers) - 1) + [TANH]
    low, high = -RNG.uniform(1, 5, dims[-1]), RNG.uniform(1, 5, dims[-1])
    net = make_mlp(layers, acts, low=low, high=high, post=POST_UNSCALE)
    obs = RNG.normal(size=(200, dims[0])) * 3
    expected = low + 0.5 * (numpy_forward(layers, acts, obs) + 1) * (high - low)
    np.testing.assert_allclose(mlp_act_batch(net, obs), expected, rtol=1e-12, atol=1e-12)


def test_clip_none_argmax_and_observation_normalisation():
    dims = (4, 8, 3)
    layers = layers_of(dims)
    acts = [TANH, LINEAR]
    obs = RNG.normal(size=(300, 4)) * 4
    mean, inv, clip = RNG.normal(size=4), RNG.uniform(0.5, 2, 4), 1.5
    x0 = np.clip((obs - mean) * inv, -clip, clip)
    raw = numpy_forward(layers, acts, x0)
    kw = dict(obs_mean=mean, obs_inv_std=inv, obs_clip=clip)
    net = make_mlp(layers, acts, low=[-1, -1, -1], high=[1, 1, 1], post=POST_NONE, **kw)
    np.testing.assert_allclose(mlp_act_batch(net, obs), raw, rtol=1e-12, atol=1e-12)
    net = make_mlp(layers, acts, low=[-0.5, 0, -2], high=[0.5, 1, 2], post=POST_CLIP, **kw)
    np.testing.assert_allclose(
        mlp_act_batch(net, obs), np.clip(raw, [-0.5, 0, -2], [0.5, 1, 2]), atol=1e-12
    )
    table = np.array([[0.0], [5.0], [-5.0]])
    net = make_mlp(layers, acts, low=[-5], high=[5], post=POST_ARGMAX, table=table, **kw)
    np.testing.assert_array_equal(mlp_act_batch(net, obs)[:, 0], table[raw.argmax(axis=1), 0])


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="chain"):
        make_mlp([(np.ones((3, 2)), np.ones(3)), (np.ones((1, 4)), np.ones(1))], [RELU, LINEAR],
                 low=[-1], high=[1], post=POST_CLIP)  # fmt: skip
    with pytest.raises(ValueError, match="outputs 2 values"):
        make_mlp([(np.ones((2, 2)), np.ones(2))], [LINEAR], low=[-1], high=[1], post=POST_CLIP)
    net = make_mlp([(np.ones((1, 2)), np.ones(1))], [LINEAR], low=[-1], high=[1], post=POST_CLIP)
    with pytest.raises(ValueError, match="2 columns"):
        mlp_act_batch(net, np.ones((3, 5)))


def test_agent_file_round_trip(tmp_path):
    layers = layers_of((3, 5, 1))
    net = make_mlp(layers, [RELU, TANH], low=[-2], high=[2], post=POST_UNSCALE)
    obs = RNG.normal(size=(10, 3))
    act = mlp_act_batch(net, obs)
    path = save_agent(tmp_path / "x-ddpg", net, {"algorithm": "ddpg", "steps": 5}, obs, act)
    back, meta, check = read_agent(path)
    assert meta == {"algorithm": "ddpg", "steps": 5}
    np.testing.assert_array_equal(mlp_act_batch(back, check["obs"]), check["act"])
    with pytest.raises(UnknownNameError, match="unknown agent 'nope-ddpg'"):
        load_agent("nope-ddpg")
