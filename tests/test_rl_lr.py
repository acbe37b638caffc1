"""LR DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import lr
from stlfalsify.systems.controllers.mlp import POST_UNSCALE, RELU, TANH, make_mlp, mlp_act_batch

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.lr import reward  # noqa: E402

P = lr.LRParams()
HOVER = np.array([P.g / 2, P.g / 2], dtype=np.float32)  # N per thruster


def random_net(rng, hidden=(16, 8)):
    """A random policy on the card's 14 observations, thrusts in [0, 8] N; inputs scaled so
    that positions of tens of m and errors of a few m all move the output."""
    dims = (14, *hidden, 2)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [TANH]
    inv_std = np.array([0.1, 0.03, 3, 0.5, 0.5, 3, 0.5, 0.5, 3, 0.25, 0.25, 0.5, 0.5, 3.0])
    return make_mlp(
        layers, acts, low=[0.0, 0.0], high=[8.0, 8.0], post=POST_UNSCALE, obs_inv_std=inv_std
    )


def drl_outputs(net, xpos0, params=P):
    """The compiled DRL loop's kernel rows for the starts ``xpos0``."""
    plan_x = np.stack([lr.solve_plan(params, x)[0] for x in xpos0])
    x0 = np.stack([params.initial_state(x) for x in xpos0])
    n = round(params.T / params.Ts) + 1
    out = lr._simulate_batch_drl(
        x0, plan_x, params.model(), params.Ts, params.substeps, net, params.agent_every(), n
    )
    return dict(zip(lr._KERNEL_ROWS, out, strict=True)), plan_x


@pytest.mark.parametrize("terminate", [False, True])
def test_env_passes_gymnasium_checker(terminate):
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("lr", terminate=terminate), skip_render_check=True)


def test_reward_follows_the_card():
    assert reward(np.zeros(6)) == pytest.approx(5.0)  # 2.5 from the exponentials, 2.5 bonus
    e = np.array([2.0, 4.0, 0.6, 1.0, 2.0, 0.3])
    expect = np.exp(-2 / 3) + np.exp(-4 / 3) + 0.2 * np.exp(-0.6)
    expect += 0.1 * (np.exp(-1 / 3) + np.exp(-2 / 3) + np.exp(-0.3)) + 1.0  # only e_x < 3
    assert reward(e) == pytest.approx(expect)
    far = np.array([11.0, 12.0, 0.0, 0.0, 0.0, 0.0])
    assert reward(far) == pytest.approx(
        np.exp(-11 / 3) + np.exp(-4) + 0.2 + 0.3 + 0.5 - 20.0
    )  # both penalties


def test_env_observation_reward_and_reset():
    env = make_env("lr")
    assert env.ts == 0.2 and env.action_space.low.tolist() == [0, 0]
    assert env.action_space.high.tolist() == [8, 8]
    obs, info = env.reset(seed=0)
    assert info["xpos0"] == -10.0  # the training script's single start
    plan = lr.solve_plan(P, -10.0)[0]
    assert obs.tolist() == [-10.0, 60.0] + [0.0] * 12  # at rest on the plan's first point
    obs, r, term, trunc, _ = env.step(HOVER)
    x = lr.rk4_interval(P.initial_state(-10.0), P.g / 2, P.g / 2, P.model(), 0.2, P.substeps)
    np.testing.assert_allclose(obs[:3], plan[1, :3], rtol=1e-6)
    np.testing.assert_allclose(obs[3:6], x[:3] - plan[1, :3], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(obs[6:9], x[3:], atol=1e-6)
    np.testing.assert_allclose(obs[9:11], HOVER)  # the previous action
    np.testing.assert_allclose(obs[11:], plan[1, 3:], rtol=1e-6, atol=1e-6)
    assert r == pytest.approx(reward(np.abs(x - plan[1])))
    assert not term and not trunc
    # Reset options and the randomised start (the falsification range).
    assert env.reset(options={"xpos0": 3.0})[0][0] == 3.0
    env = make_env("lr", random_start=True)
    starts = [env.reset(seed=s)[1]["xpos0"] for s in range(40)]
    assert -5 <= min(starts) < -3 and 3 < max(starts) <= 5


def test_episodes_run_15_s_unless_terminate():
    env = make_env("lr")
    env.reset(seed=0)
    steps, total = 0, 0.0
    while True:
        steps += 1
        _, r, term, trunc, _ = env.step(np.zeros(2, dtype=np.float32))  # free fall
        total += r
        if term or trunc:
            break
    assert trunc and not term and steps == 75  # 15 s at 0.2 s, no early stop
    assert total < -500  # the y penalty once the fall passes 10 m of error
    env = make_env("lr", terminate=True)
    env.reset(seed=0)
    for _ in range(75):
        obs, _, term, trunc, _ = env.step(np.zeros(2, dtype=np.float32))
        if term or trunc:
            break
    assert term and not trunc and abs(obs[4]) > 10  # the ungated isdone: e_y > 10


@pytest.mark.parametrize("ts", [0.2, 0.1])
def test_compiled_loop_matches_the_environment_step_by_step(ts):
    # At Ts = 0.1 the card's 50-interval plan (5 s) cannot land from 60 m with 8 N thrusters
    # (it needs at least 5.1 s), so the RQ1 timing is tested on a 10-s plan.
    params = lr.LRParams(Ts=ts, planner_intervals=round(10 / ts))
    every = params.agent_every()
    net = random_net(np.random.default_rng(4))
    out, plan_x = drl_outputs(net, [-2.5], params)
    env = make_env("lr", params=params, xpos0=-2.5)
    obs, _ = env.reset(seed=0)
    n = out["x"].shape[1]
    state = np.stack([out[name][0] for name in lr._KERNEL_ROWS[:6]])
    thrust = np.stack([out["u1"][0], out["u2"][0]])
    for j in range(env.max_steps):
        k = j * every
        ref = plan_x[0, min(k, plan_x.shape[1] - 1)]
        np.testing.assert_allclose(obs[:3], ref[:3], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(obs[3:6], state[:3, k] - ref[:3], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(obs[6:9], state[3:, k], rtol=1e-5, atol=1e-5)
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        np.testing.assert_allclose(action, thrust[:, k], rtol=1e-4, atol=1e-4)
        # The agent's thrusts are held until its next sample (RQ1's Ts = 0.1: two samples).
        assert np.all(thrust[:, k : k + every] == thrust[:, k : k + 1])
        obs, _, _, _, _ = env.step(thrust[:, k])  # the loop's own float64 thrusts
    assert env.max_steps * every == n - 1  # the last sample closes the 15 s


def test_drl_loop_is_batched():
    net = random_net(np.random.default_rng(1))
    out, _ = drl_outputs(net, [-4.0, 0.5, 3.5])
    one, _ = drl_outputs(net, [0.5])
    for name in lr._KERNEL_ROWS:
        np.testing.assert_array_equal(out[name][1], one[name][0])
    assert 0 <= out["u1"].min() and out["u2"].max() <= 8


def test_drl_entry_shares_inputs_outputs_and_specs_with_lr_t(monkeypatch):
    net = random_net(np.random.default_rng(2))
    monkeypatch.setattr(lr, "load_agent", lambda agent_id: (net, {"id": agent_id}))
    bench = lr._drl_factory("lr-ddpg")()
    reference = lr.make_lr_t()
    assert bench.id == "lr-ddpg" and bench.system.name == "lr-ddpg"
    assert dict(bench.spec_texts) == dict(reference.spec_texts)
    assert bench.inputs.names == reference.inputs.names
    assert bench.system.outputs == reference.system.outputs
    theta = np.array([[-4.2], [1.3]])
    trace = bench.system.simulate(bench.inputs.signals(theta, bench.system.times))
    out, plan_x = drl_outputs(net, theta[:, 0])
    for name in lr._KERNEL_ROWS:
        np.testing.assert_array_equal(trace[name], out[name])
    index = np.minimum(np.arange(trace["x"].shape[1]), P.planner_intervals)
    np.testing.assert_allclose(trace["x_error"], np.abs(plan_x[:, index, 0] - trace["x"]))
    assert np.isfinite(robustness(bench.spec("S1-rq2"), trace)).all()
    with pytest.raises(ValueError, match="multiple"):
        lr._drl_factory("lr-ddpg")(agent_ts=0.3)
