"""SC DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import make, sc
from stlfalsify.systems.controllers.mlp import (
    LINEAR,
    POST_ARGMAX,
    POST_CLIP,
    RELU,
    make_mlp,
    mlp_act_batch,
)

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.sc import DISCRETE_ACTIONS  # noqa: E402
from stlfalsify.rl.recipes import all_recipes  # noqa: E402

# Observation scaling of the random test networks (the agents see raw [Tw, Fa, Q, Pm, e]).
OBS_MEAN = np.array([80.0, 108.0, 9060.0, 88.0, 0.0])
OBS_INV_STD = np.array([1.0, 0.2, 2e-3, 1.0, 2.0])


def random_net(rng, hidden=(64, 32), n_out=1, discrete=False):
    """A random MLP of the card's sizes acting around the steady offset +4.2 kg/s."""
    dims = (5, *hidden, n_out)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o) * 0.1)
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [LINEAR]
    norm = dict(obs_mean=OBS_MEAN, obs_inv_std=OBS_INV_STD)
    if discrete:
        table = DISCRETE_ACTIONS[:, None]
        return make_mlp(
            layers, acts, low=[3.9926], high=[3.99284], post=POST_ARGMAX, table=table, **norm
        )
    w, b = layers[-1]
    layers[-1] = (w * 0.5, b + 4.2)
    return make_mlp(layers, acts, low=[-107.888], high=[92.112], post=POST_CLIP, **norm)


def constant_net(offset):
    """A network whose action is ``offset`` (kg/s) whatever it observes."""
    return make_mlp(
        [(np.zeros((1, 5)), np.array([offset]))],
        [LINEAR],
        low=[-1200.0],
        high=[500.0],
        post=POST_CLIP,
    )


@pytest.mark.parametrize("discrete", [False, True])
def test_env_passes_gymnasium_checker(discrete):
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("sc", discrete=discrete), skip_render_check=True)


def test_action_spaces_follow_the_card():
    env = make_env("sc")
    p = sc.SCParams()
    assert env.action_space.low[0] == pytest.approx(-p.f_cw)  # F_cw + u = 0
    assert env.action_space.high[0] == pytest.approx(200.0 - p.f_cw)  # F_cw + u = 200
    assert env.action_table is None
    disc = make_env("sc", discrete=True)
    assert disc.action_space.n == 25 and disc.action_table.shape == (25, 1)
    np.testing.assert_allclose(disc.action_table[[0, 12, 24], 0], [3.99260, 3.99272, 3.99284])
    assert disc.offset(24) == pytest.approx(3.99284, abs=1e-12)


def test_ddpg_box_keeps_the_rewarded_crash_out_of_reach():
    """On the effective box an immediate crash out-earns every surviving policy (the reward
    has no termination penalty); the box (-10, 10) excludes it, and in the DDPG recipe's
    (3.5, 4.5) both ends survive the episode."""

    def episode_return(env, u):
        env.reset(seed=0, options={"fs": [4.0]})
        total, steps = 0.0, 0
        while True:
            _, r, term, trunc, _ = env.step(np.array([u], dtype=np.float32))
            total, steps = total + r, steps + 1
            if term or trunc:
                return total, steps

    full = make_env("sc")
    crash, crash_steps = episode_return(full, float(full.action_space.low[0]))
    track, track_steps = episode_return(full, 4.178)
    assert crash_steps < 40 and track_steps == 400 and crash > track
    boxed = make_env("sc", u_box=(-10.0, 10.0))
    assert boxed.action_space.low[0] == -10.0 and boxed.action_space.high[0] == 10.0
    assert boxed.offset(np.array([-107.0])) == -10.0
    worst, worst_steps = episode_return(boxed, -10.0)
    assert worst_steps == 351 and worst < track < crash
    recipe = make_env("sc", **all_recipes()["sc-ddpg"].env_options)
    low, high = recipe.action_space.low[0], recipe.action_space.high[0]
    assert low < DISCRETE_ACTIONS[0] < DISCRETE_ACTIONS[-1] < high
    assert all(episode_return(recipe, float(u))[1] == 400 for u in (low, high))
    with pytest.raises(ValueError, match="u_box"):
        make_env("sc", u_box=(1.0, -1.0))


def test_reset_draws_the_training_input_and_starts_at_the_equilibrium():
    env = make_env("sc")
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == pytest.approx([80.0, 107.8880952, 9062.6, 90.0, 0.0], rel=1e-6)
    fs = env._fs
    assert fs.size == 401 and ((fs >= 3.99) & (fs <= 4.01)).all()
    levels = fs[::50]
    np.testing.assert_array_equal(fs, np.repeat(levels, 50)[:401])  # a new value every 5 s
    assert np.unique(levels).size == levels.size
    env.reset(seed=1)
    assert not np.array_equal(env._fs, fs)


def test_reward_termination_and_truncation_follow_the_card():
    env = make_env("sc")
    env.reset(seed=0, options={"fs": [4.0]})
    obs, r, term, trunc, _ = env.step(np.array([0.0]))
    assert r == pytest.approx(-np.tanh(abs(obs[4])), abs=1e-7) and not term and not trunc
    # u = 0 holds P = 90 against the set-point 87: |e| = 3 > 1 terminates once t > 35 s.
    steps = 1
    while not (term or trunc):
        obs, r, term, trunc, _ = env.step(np.array([0.0]))
        steps += 1
    assert term and steps == 351 and obs[4] == pytest.approx(3.0, abs=1e-6)
    assert r == pytest.approx(-np.tanh(3.0), abs=1e-6)
    # No cooling: the pressure runs away, termination once |e| > 100.
    env.reset(seed=0, options={"fs": [4.0]})
    errors = []
    while True:
        obs, r, term, _, _ = env.step(env.action_space.low)
        errors.append(obs[4])
        if term:
            break
    assert errors[-1] > 100 and max(errors[:-1]) <= 100 and len(errors) < 100
    # The card's steady offset for 87 kPa at Fs = 4: the episode runs to its 400 steps.
    env.reset(seed=0, options={"fs": [4.0]})
    steps = 0
    while True:
        obs, _, term, trunc, _ = env.step(np.array([4.178]))
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == 400 and abs(obs[4]) < 0.01


@pytest.mark.parametrize("delay", [0.0, 5.0])
@pytest.mark.parametrize("discrete", [False, True])
def test_compiled_loop_matches_the_environment_step_by_step(discrete, delay):
    rng = np.random.default_rng(7)
    hidden = (256, 128, 64) if discrete else (64, 32)
    net = random_net(rng, hidden, 25 if discrete else 1, discrete)
    p = sc.SCParams(input_delay=delay)
    n = 351
    fs = np.repeat(rng.uniform(3.99, 4.01, 8), 50)[:n]
    out = sc._simulate_batch_drl(
        fs[None],
        sc.setpoint(p, np.arange(n) * p.dt),
        sc.initial_state(p),
        sc.plant_array(p),
        net,
        p.agent_u_min,
        p.agent_u_max,
        1,
        p.dt,
        1,
        round(delay / p.dt),
    )
    o = dict(zip(sc.OUTPUTS, out[:, 0], strict=True))
    env = make_env("sc", params=p, horizon=35.0, discrete=discrete)
    obs, _ = env.reset(seed=0, options={"fs": fs})
    for k in range(n - 1):
        expected = [o["Tw"][k], o["Fa"][k], o["Q"][k], o["Pm"][k], o["error"][k]]
        np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-5)
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        assert action[0] == pytest.approx(o["u"][k], rel=1e-5, abs=1e-5)
        step = (
            int(np.argmin(np.abs(DISCRETE_ACTIONS - o["u"][k]))) if discrete else o["u"][k : k + 1]
        )
        obs, _, term, trunc, _ = env.step(step)
        assert not term and trunc == (k == n - 2)
    assert o["Fs_plant"][: round(delay / p.dt)].sum() == 0.0


def test_drl_entry_shares_inputs_and_specs_and_reproduces_the_card(monkeypatch):
    # The card's PPO/A2C observation: their 25 actions are in effect a constant offset of
    # about +3.9927 kg/s, which gives P = 87.52 / 87.18 / 87.14 kPa at 10 / 20 / 30 s at
    # Fs = 4 (the measured pressure Pm; P is 87.48 at 10 s) and stays in the S1 band for
    # every admissible input.
    monkeypatch.setattr(sc, "load_agent", lambda agent_id: (constant_net(3.9927), {}))
    bench = sc._drl_factory("sc-ppo")()
    ref = make("sc-t")
    assert bench.id == "sc-ppo" and bench.system.name == "sc-ppo"
    assert bench.spec_texts == ref.spec_texts and bench.inputs.names == ref.inputs.names
    assert bench.system.outputs == ref.system.outputs
    times = bench.system.times
    tr = bench.system.simulate(np.full((1, times.size, 1), 4.0))
    at = [round(t / 0.1) for t in (10, 20, 30)]
    np.testing.assert_allclose(tr["Pm"][0, at], [87.52, 87.18, 87.14], atol=0.005)
    np.testing.assert_allclose(tr["u"], 3.9927)
    np.testing.assert_allclose(tr["Fcw"], sc.SCParams().f_cw + 3.9927)
    corners = np.array([np.full(7, 3.99), np.full(7, 4.01)])
    theta = np.vstack([corners, np.random.default_rng(0).uniform(3.99, 4.01, (20, 7))])
    rho = robustness(bench.spec("S1"), bench.system.simulate(bench.inputs.signals(theta, times)))
    assert rho.min() > 0
    # The agent's Saturation [-1200, 500] and the actuator limit [0, 200].
    monkeypatch.setattr(sc, "load_agent", lambda agent_id: (constant_net(-5000.0), {}))
    tr = sc._drl_factory("sc-ddpg")().system.simulate(np.full((1, times.size, 1), 4.0))
    assert tr["u"].max() == -1200.0 and tr["Fcw"].max() == 0.0
