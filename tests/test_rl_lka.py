"""LKA DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlfalsify.systems import lka
from stlfalsify.systems.controllers.mlp import (
    POST_ARGMAX,
    POST_UNSCALE,
    RELU,
    TANH,
    make_mlp,
    mlp_act_batch,
)

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.lka import ACTION_TABLE, RECIPES, base_reward, shaped_reward  # noqa: E402

PARAMS = lka.LKAParams()
ROAD = lka.road_curvature(15.0, np.arange(151) * 0.1)


def random_net(rng, hidden=(64, 128, 256, 64), table=None):
    """A random MLP of the DDPG actor's sizes (or an argmax policy over ``table``)."""
    n_out = 1 if table is None else table.shape[0]
    dims = (6, *hidden, n_out)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    # observations are unnormalised: scale e1, e2 and the rates so the policy varies
    inv_std = np.array([1.0, 3.0, 5.0, 20.0, 2.0, 10.0])
    if table is None:
        acts = [RELU] * len(hidden) + [TANH]
        return make_mlp(
            layers, acts, low=[-0.5], high=[0.5], post=POST_UNSCALE, obs_inv_std=inv_std
        )
    acts = [RELU] * len(hidden) + [0]
    return make_mlp(
        layers,
        acts,
        low=table.min(axis=0),
        high=table.max(axis=0),
        post=POST_ARGMAX,
        table=table,
        obs_inv_std=inv_std,
    )


def run_drl(net, vx, e1_0, e2_0, rho=ROAD):
    """Kernel rows (e1, e2, steering, curvature, Vy, r) of one DRL run."""
    out = lka._simulate_batch_drl(
        np.array([vx]), np.array([e1_0]), np.array([e2_0]), rho[None], PARAMS.vehicle(), 0.1, net
    )
    return out[:, 0]


@pytest.mark.parametrize("discrete", [False, True])
def test_env_passes_gymnasium_checker(discrete):
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("lka", discrete=discrete), skip_render_check=True)


def test_reset_draws_the_cards_ranges_and_takes_options():
    env = make_env("lka")
    draws = np.array([[*env.reset(seed=s)[0][[1, 3]], env._vx] for s in range(400)])
    for col, (lo, hi) in enumerate([(-0.5, 0.5), (-0.1, 0.1), (10.0, 30.0)]):
        assert lo <= draws[:, col].min() and draws[:, col].max() <= hi
        assert draws[:, col].mean() == pytest.approx((lo + hi) / 2, abs=0.06 * (hi - lo))
        assert draws[:, col].std() == pytest.approx((hi - lo) / math.sqrt(12), rel=0.1)
    obs, info = env.reset(seed=0, options={"Vx": 20.0, "e1_initial": 0.3, "e2_initial": -0.05})
    # [int e1, e1, int e2, e2, e1' = Vx e2 + Vy, e2' = r - Vx rho], Vy = r = 0
    expected = [0.0, 0.3, 0.0, -0.05, 20.0 * -0.05, -20.0 * ROAD[0]]
    assert obs.tolist() == pytest.approx(expected, rel=1e-6)
    assert info["Vx"] == 20.0
    own = make_env("lka", params=lka.LKAParams(curvature_speed=None))
    obs, _ = own.reset(seed=0, options={"Vx": 20.0, "e1_initial": 0.0, "e2_initial": 0.0})
    assert obs[5] == pytest.approx(
        -20.0 * lka.road_curvature(20.0, np.arange(151) * 0.1)[0], rel=1e-6
    )


def test_reward_is_the_models_chart():
    assert base_reward(0.0, 0.0) == 2.0
    eps = 0.8  # beyond max_late_dev = 0.75: the steep penalty
    expected = math.exp(-(2.4**2)) + math.exp(-(1.6**2)) - 2 * math.tanh(15 * 0.05)
    assert base_reward(eps, eps) == pytest.approx(expected)
    assert base_reward(0.2, 0.0) == pytest.approx(math.exp(-0.36) + 1 - 0.5 * math.tanh(1.0))
    # MSR: from r_prev = 0 the rise is huge, r ~ p pi / 2; a small change passes r0 through
    assert shaped_reward(2.0, 0.0) == pytest.approx(math.pi, rel=1e-6)
    assert shaped_reward(1.9, 2.0) == 1.9 and shaped_reward(2.0, 1.9) == 2.0
    p = 1.0 + 1e-8  # x = (p - q) / q + 1 = 10 > 5: shaped
    assert shaped_reward(1.0, 0.1) == pytest.approx(p + (math.atan(10 * math.pi / 10) - 1) * p)
    assert shaped_reward(-1.0, 0.0) == -1.0  # a fall is never shaped


def test_step_reward_termination_and_truncation_follow_the_card():
    env = make_env("lka")
    obs, _ = env.reset(seed=0, options={"Vx": 15.0, "e1_initial": 0.2, "e2_initial": 0.04})
    obs, r, term, trunc, _ = env.step(np.array([0.0], dtype=np.float32))
    assert obs[0] == pytest.approx(0.1 * 0.2) and obs[2] == pytest.approx(0.1 * 0.04)
    # after the t = 0 chart (r_prev ~ pi r0) the reward falls: the unshaped r0 of |e1|, |e1|
    assert r == pytest.approx(base_reward(abs(obs[1]), abs(obs[1])), rel=1e-6)
    fixed = make_env("lka", fix_yaw_wiring=True)
    fixed.reset(seed=0, options={"Vx": 15.0, "e1_initial": 0.2, "e2_initial": 0.04})
    obs, r, _, _, _ = fixed.step(np.array([0.0], dtype=np.float32))
    assert r == pytest.approx(base_reward(abs(obs[1]), abs(obs[3])), rel=1e-6)
    env.reset(seed=0, options={"Vx": 25.0, "e1_initial": 0.5, "e2_initial": 0.1})
    steps, worst = 0, 0.0
    while True:  # full left lock: the car leaves the lane, the episode still runs 15 s
        steps += 1
        obs, r, term, trunc, _ = env.step(np.array([0.5], dtype=np.float32))
        worst = max(worst, abs(obs[1]))
        assert not term
        if trunc:
            break
    assert steps == 150 and worst > 1.5  # |e1| > terminate_error does not end it


def test_discrete_actions_are_the_a2c_set():
    env = make_env("lka", discrete=True)
    assert env.action_space == gym.spaces.Discrete(11)
    np.testing.assert_allclose(env.action_table[:, 0], np.arange(-5, 6) / 10, atol=1e-12)
    cont = make_env("lka")
    opts = {"Vx": 12.0, "e1_initial": -0.1, "e2_initial": 0.02}
    env.reset(seed=0, options=opts)
    cont.reset(seed=0, options=opts)
    for index in (10, 0, 7):
        a, *_ = env.step(index)
        b, *_ = cont.step(np.array([ACTION_TABLE[index, 0]], dtype=np.float32))
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)  # float32 action vs table


@pytest.mark.parametrize("discrete", [False, True])
def test_compiled_loop_matches_the_environment_step_by_step(discrete):
    rng = np.random.default_rng(5)
    net = random_net(rng, (128,), ACTION_TABLE) if discrete else random_net(rng)
    vx, e1_0, e2_0 = 22.0, 0.3, -0.05
    out = run_drl(net, vx, e1_0, e2_0)
    assert np.unique(np.round(out[2], 6)).size > 2  # the policy acts, not one constant
    env = make_env("lka", discrete=discrete)
    obs, _ = env.reset(seed=0, options={"Vx": vx, "e1_initial": e1_0, "e2_initial": e2_0})
    integral = np.zeros(2)
    for k in range(151):
        e1, e2, delta, rho, vy, r = out[:, k]
        expected = [integral[0], e1, integral[1], e2, vx * e2 + vy, r - vx * rho]
        assert obs.tolist() == pytest.approx(expected, rel=1e-5, abs=1e-6)
        integral += 0.1 * np.array([e1, e2])
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        if discrete:
            index = int(np.flatnonzero(np.isclose(ACTION_TABLE[:, 0], action[0]))[0])
            assert ACTION_TABLE[index, 0] == delta
            obs, _, _, trunc, _ = env.step(index)
        else:
            assert action[0] == pytest.approx(delta, abs=1e-5)
            obs, _, _, trunc, _ = env.step(action.astype(np.float32))
        assert trunc == (k == 149)
        if trunc:
            break


def test_drl_entry_shares_the_lka_t_inputs_specs_and_outputs(monkeypatch):
    net = random_net(np.random.default_rng(1), hidden=(16,))
    monkeypatch.setattr(lka, "load_agent", lambda agent_id: (net, {"id": agent_id}))
    entry = lka._drl_factory("lka-sac")(vx_max=30.0)
    trad = lka.make_lka_t()
    assert entry.id == "lka-sac" and entry.system.name == "lka-sac"
    assert entry.spec_texts == trad.spec_texts
    assert entry.system.outputs == trad.system.outputs
    assert [s.name for s in entry.system.inputs] == [s.name for s in trad.system.inputs]
    theta = np.array([[28.0, -0.4, 0.08], [11.0, 0.1, 0.0]])
    trace = entry.system.simulate(entry.inputs.signals(theta, entry.system.times))
    for row, (vx, e1_0, e2_0) in enumerate(theta):
        out = run_drl(net, vx, e1_0, e2_0)
        np.testing.assert_array_equal(trace["lateral_deviation"][row], out[0])
        np.testing.assert_array_equal(trace["steering"][row], out[2])
        np.testing.assert_array_equal(trace["yaw_error"][row], np.abs(out[1]))
    assert np.all(np.abs(trace["steering"]) <= 0.5)


def test_recipes_carry_the_cards_networks():
    assert set(RECIPES) == {"lka-ddpg", "lka-ppo", "lka-a2c", "lka-sac"}
    assert RECIPES["lka-ddpg"].policy["net_arch"]["pi"] == [64, 128, 256, 64]
    assert RECIPES["lka-sac"].hyper["gamma"] == 0.5
    for agent in ("lka-a2c", "lka-ppo"):
        assert RECIPES[agent].env_options == {"discrete": True}
        assert RECIPES[agent].policy["net_arch"] == {"pi": [128], "vf": [128]}
    for recipe in RECIPES.values():
        make_env(recipe.system, **recipe.env_options)
