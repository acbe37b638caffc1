"""AFC DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import afc, make
from stlfalsify.systems.controllers.mlp import (
    LINEAR,
    POST_CLIP,
    POST_UNSCALE,
    RELU,
    TANH,
    make_mlp,
    mlp_act_batch,
)

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.afc import RECIPES, base_reward, shaped_reward  # noqa: E402

# Observation scaling of the random test networks (the agents see raw observations).
OBS_MEAN = np.array([105.0, 35.0, 7.0, 14.7, 14.7, 14.7, 0.05])
OBS_INV_STD = np.array([0.1, 0.05, 1.0, 2.0, 1.0, 2.0, 10.0])


def random_net(rng, n_obs=7, hidden=(64, 128, 64)):
    """A random ReLU MLP of the card's sizes, tanh-scaled onto [0.13, 1.66] g/s."""
    dims = (n_obs, *hidden, 1)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o) * 0.1)
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    return make_mlp(
        layers,
        [RELU] * len(hidden) + [TANH],
        low=[0.13],
        high=[1.66],
        post=POST_UNSCALE,
        obs_mean=OBS_MEAN[:n_obs],
        obs_inv_std=OBS_INV_STD[:n_obs],
    )


def constant_net(fuel, n_obs=7):
    """A network whose action is ``fuel`` (g/s) whatever it observes."""
    return make_mlp(
        [(np.zeros((1, n_obs)), np.array([fuel]))], [LINEAR], low=[0.0], high=[5.0], post=POST_CLIP
    )


@pytest.mark.parametrize("observations", [6, 7])
def test_env_passes_gymnasium_checker(observations):
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("afc", observations=observations), skip_render_check=True)


def test_spaces_reset_and_training_inputs_follow_the_card():
    env = make_env("afc")
    assert env.ts == 0.1 and env.max_steps == 300
    assert env.action_space.low[0] == np.float32(0.13) and env.action_space.high[0] == np.float32(
        1.66
    )
    obs, _ = env.reset(seed=0)
    omega = env._speed[0] * np.pi / 30
    # t = 0: throttle 0, sonic throttle flow f(0) g(pr) at p_m = 0.982, AF = 14.7, mu^- = 0
    maf = afc.throttle_flow_poly(0.0) * 2 * np.sqrt(0.982 - 0.982**2)
    np.testing.assert_allclose(obs, [omega, 0.0, maf, 14.7, 14.7, 14.7, 0.0], rtol=1e-6)
    for signal, (lo, hi) in ((env._pedal, (8.8, 69.0)), (env._speed, (900.0, 1100.0))):
        assert signal.size == 301 and ((signal >= lo) & (signal <= hi)).all()
        levels = signal[::20]
        np.testing.assert_array_equal(signal, np.repeat(levels, 20)[:301])  # every 2 s
        assert np.unique(levels).size == levels.size
    pedal = env._pedal.copy()
    env.reset(seed=1)
    assert not np.array_equal(env._pedal, pedal)
    assert make_env("afc", observations=6).reset(seed=0)[0].shape == (6,)
    env.reset(seed=0, options={"pedal": 30.0, "speed": [1000.0]})
    assert env._pedal.tolist() == [30.0] and env._speed.tolist() == [1000.0]


def test_rewards_follow_the_card():
    mu, m = 0.05, 0.03
    assert base_reward("A", mu, 0.1, 0.5, 0.4) == pytest.approx(
        1.5 * math.exp(-0.8) - 0.005 - 0.001
    )
    assert base_reward("A", 0.3, 0.1, 0.0, 0.0) == pytest.approx(
        1.5 * math.exp(-4.8) - math.tanh(0.5)
    )
    assert base_reward("C", 0.01, m, 1.0, 0.0) == pytest.approx(5 * math.exp(-0.1) + 1)
    assert base_reward("C", mu, m, 1.0, 0.0) == pytest.approx(
        5 * math.exp(-0.5) - 5 * math.tanh(0.1)
    )
    assert base_reward("D", 0.01, m, 1.0, 0.0) == pytest.approx(math.exp(-0.0625) + 1)
    assert base_reward("D", mu, m, 0, 0) == pytest.approx(math.exp(-1.5625) - math.tanh(0.05))
    # MSR shaping: a large relative rise is boosted, anything else passes through
    p = 1.0 + 1e-8
    assert shaped_reward(1.0, 0.1) == pytest.approx(p + (math.atan(10.0 * math.pi / 10) - 1) * p)
    assert shaped_reward(1.0, 0.9) == 1.0 and shaped_reward(0.2, 1.0) == 0.2


def test_step_reward_termination_and_truncation():
    env = make_env("afc")  # PPO / A2C: R-A, max_mu 0.1, mu_tol 0.2, time_tol 3
    env.reset(seed=0, options={"pedal": 30.0, "speed": 1000.0})
    obs, r, term, trunc, info = env.step(np.array([0.449], dtype=np.float32))
    assert info["fuel"] == pytest.approx(0.449, abs=1e-7)
    mu = obs[6]  # the delayed mu of the state after the action
    assert r == pytest.approx(base_reward("A", float(mu), 0.1, 0.449, 0.0), rel=1e-6)
    assert not term and not trunc
    assert env.fuel(np.array([5.0])) == 1.66 and env.fuel(np.array([0.0])) == 0.13
    # Near the steady fuel (card §4: 0.449 g/s at 30 deg, 1000 rpm) the episode runs 300 steps
    steps = 1
    while not (term or trunc):
        obs, r, term, trunc, _ = env.step(np.array([0.449], dtype=np.float32))
        steps += 1
    assert trunc and not term and steps == 300 and obs[6] < 0.01
    # Far too much fuel: mu^- > 0.2 early, but termination only after t > 3 s
    env.reset(seed=0, options={"pedal": 30.0, "speed": 1000.0})
    steps, mus = 0, []
    while True:
        obs, r, term, trunc, _ = env.step(np.array([1.66], dtype=np.float32))
        steps += 1
        mus.append(obs[6])
        if term or trunc:
            break
    assert term and steps == 31 and max(mus[:10]) > 0.2  # t = 3.1 s is the first t > 3
    ddpg = make_env("afc", **RECIPES["afc-ddpg"].env_options)
    ddpg.reset(seed=0, options={"pedal": 30.0, "speed": 1000.0})
    steps = 0
    while True:
        _, r, term, _, _ = ddpg.step(np.array([1.66], dtype=np.float32))
        steps += 1
        if term:
            break
    assert steps == 51  # time_tol 5 s


@pytest.mark.parametrize(("n_obs", "agent_ts"), [(7, 0.1), (6, 0.1), (7, 0.05)])
def test_compiled_loop_matches_the_environment_step_by_step(n_obs, agent_ts):
    rng = np.random.default_rng(5)
    net = random_net(rng, n_obs)
    p = afc.AFCParams(agent_ts=agent_ts)
    n = 151  # 15 s, the inputs steps at 3, 6, 9, 12 s
    pedal = np.repeat(rng.uniform(8.8, 61.1, 6), 30)[:n]
    speed = np.repeat(rng.uniform(900, 1100, 6), 30)[:n]
    out = afc._simulate_batch_drl(
        pedal[None],
        speed[None],
        afc.plant_array(p),
        afc.controller_array(p),
        net,
        p.ticks_per_sample,
        p.ticks_per_agent_sample,
        p.substeps,
    )
    o = dict(zip(afc.OUTPUTS, out[:, 0], strict=True))
    env = make_env("afc", params=p, observations=n_obs, horizon=15.0, time_tol=100.0)
    obs, _ = env.reset(seed=0, options={"pedal": pedal, "speed": speed})
    per_grid = round(0.1 / agent_ts)
    for step in range(env.max_steps):
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        if step % per_grid == 0:
            k = step // per_grid
            assert obs[5] == pytest.approx(o["AF"][k], rel=1e-6)
            assert obs[1] == pytest.approx(o["theta"][k], rel=1e-6, abs=1e-6)
            assert obs[4] == pytest.approx(o["AFref"][k], rel=1e-7)
            assert action[0] == pytest.approx(o["fuel"][k], rel=1e-5)
            assert obs[2] == pytest.approx(o["maf"][k], rel=1e-6)
        obs, _, term, trunc, _ = env.step(action.astype(np.float32))
        assert not term and trunc == (step == env.max_steps - 1)
    assert o["AF"][-1] == pytest.approx(obs[5], rel=1e-6)


def test_drl_entry_shares_inputs_and_specs(monkeypatch):
    monkeypatch.setattr(afc, "load_agent", lambda agent_id: (constant_net(0.449), {}))
    bench = afc._drl_factory("afc-ppo")()
    ref = make("afc-t")
    assert bench.id == "afc-ppo" and bench.system.name == "afc-ppo"
    assert bench.spec_texts == ref.spec_texts and bench.inputs.names == ref.inputs.names
    assert bench.system.outputs == ref.system.outputs
    times = bench.system.times
    u = np.empty((1, times.size, 2))
    u[..., 0], u[..., 1] = 30.0, 1000.0
    tr = bench.system.simulate(u)
    np.testing.assert_allclose(tr["fuel"], 0.449)
    assert tr["AFref"].min() == tr["AFref"].max() == 14.7
    assert tr["mode"][0, 99] == 1 and tr["mode"][0, 101] == 0  # the controller runs behind
    # the card's steady fuel 0.449 g/s gives mu ~ 0 once the start-up has settled
    assert tr["mu"][0, 150:].max() < 0.01
    assert robustness(bench.spec("S1"), tr)[0] == pytest.approx(0.2 - tr["mu"].max())
    # the Saturation [0.13, 1.66] behind the agent
    monkeypatch.setattr(afc, "load_agent", lambda agent_id: (constant_net(3.0, 6), {}))
    tr = afc._drl_factory("afc-ddpg")().system.simulate(u)
    assert tr["fuel"].max() == 1.66
