"""APV DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import apv
from stlfalsify.systems.apv_planner import arc_step
from stlfalsify.systems.controllers.mlp import POST_UNSCALE, RELU, TANH, make_mlp, mlp_act_batch

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.apv import reward  # noqa: E402

P = apv.APVParams()
HIGH = np.array([6.0, 0.785])
STILL = np.zeros(2, dtype=np.float32)


def random_net(rng, hidden=(16, 8)):
    """A random policy on the card's 5 observations, actions in the card's box."""
    dims = (5, *hidden, 2)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [TANH]
    return make_mlp(layers, acts, low=-HIGH, high=HIGH, post=POST_UNSCALE)


def drl_outputs(net, starts):
    """The compiled DRL loop's kernel rows for the start positions ``starts`` (B, 2)."""
    starts = np.asarray(starts, dtype=float)
    poses = np.column_stack([starts, np.zeros(len(starts))])
    plans = np.stack([apv.plan_states(P, x, y) for x, y in starts])
    n = round(P.horizon / P.dt) + 1
    out = apv._simulate_batch_drl(poses, plans, n, P.dt, P.wheelbase, P.u_max(), net)
    return dict(zip(apv._ROWS, out, strict=True))


@pytest.mark.parametrize("options", [{}, {"terminate": False}, {"random_start": True}])
def test_env_passes_gymnasium_checker(options):
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("apv", **options), skip_render_check=True)


def test_reward_follows_the_card_with_its_tanh_bug():
    assert reward(np.zeros(3), np.zeros(2)) == pytest.approx(6.0 - 2.0 * np.tanh(2.0))
    e, a = np.array([0.5, 1.0, 0.2]), np.array([-3.0, 0.4])
    p = 2.0 * np.exp(-1.5 * e)
    expect = p.sum() - np.tanh(0.5) - np.tanh(p[1]) - np.tanh(p[2]) - 0.03 - 0.04
    assert reward(e, a) == pytest.approx(expect)


def test_env_observation_reward_and_reset():
    env = make_env("apv")
    assert env.ts == 0.1 and env.action_space.high.tolist() == pytest.approx([6.0, 0.785])
    obs, info = env.reset(seed=0)
    plan = apv.plan_states(P, 4.0, 12.0)
    assert info["start"] == (4.0, 12.0)  # the card's deterministic start
    np.testing.assert_allclose(obs, [*(plan[1] - [4.0, 12.0, 0.0]), 0, 0], atol=1e-6)
    action = np.array([-5.0, 0.3], dtype=np.float32)
    obs, r, term, trunc, _ = env.step(action)
    pose = np.array(arc_step(4.0, 12.0, 0.0, -5.0, float(np.float32(0.3)), 0.1, 2.8))
    signed = plan[2] - pose  # the preview row one step ahead
    np.testing.assert_allclose(obs, [*signed, -5.0, 0.3], rtol=1e-6, atol=1e-6)
    assert r == pytest.approx(reward(np.abs(signed), action.astype(float)), rel=1e-6)
    assert not term and not trunc
    assert env.reset(options={"xpos": 3.5, "ypos": 12.5})[1]["start"] == (3.5, 12.5)
    env = make_env("apv", random_start=True)
    starts = np.array([env.reset(seed=s)[1]["start"] for s in range(30)])
    assert np.all((starts >= [3, 11]) & (starts <= [5, 13])) and starts.std(axis=0).min() > 0.3


@pytest.mark.parametrize(("shift", "stops"), [(-3.5, True), (3.5, False)])
def test_termination_reads_the_signed_errors(shift, stops):
    env = make_env("apv")
    env.reset(seed=0)
    env._pose = env._plan[2] + [shift, 0.0, 0.0]  # x_ref - x = -shift after a standing step
    obs, r, term, _, _ = env.step(STILL)
    assert obs[0] == pytest.approx(-shift) and term == stops
    assert r == pytest.approx(reward(np.array([3.5, 0.0, 0.0]), np.zeros(2)), abs=1e-6)


def run_standing(env):
    """Steps of a standing car until the episode ends, and the last step's result."""
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        result = env.step(STILL)
        if result[2] or result[3]:
            return steps, result


def test_episodes_stop_early_unless_gated():
    steps, (obs, _, term, _, _) = run_standing(make_env("apv"))  # the plan drives away
    assert term and steps < 120 and (obs[0] > 3 or obs[1] > 3 or obs[2] > 2)
    steps, (_, _, term, trunc, _) = run_standing(make_env("apv", terminate=False))
    assert trunc and not term and steps == 120  # 12 s at 0.1 s


def test_compiled_loop_matches_the_environment_step_by_step():
    net = random_net(np.random.default_rng(6))
    out = drl_outputs(net, [[3.4, 12.6]])
    env = make_env("apv", terminate=False)
    obs, _ = env.reset(seed=0, options={"xpos": 3.4, "ypos": 12.6})
    for k in range(env.max_steps):
        pose = np.array([out[name][0, k] for name in ("x", "y", "theta")])
        ref = np.array([out[name][0, k] for name in ("x_ref", "y_ref", "theta_ref")])
        np.testing.assert_allclose(obs[:3], ref - pose, rtol=1e-5, atol=1e-5)
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        applied = np.array([out["v"][0, k], out["delta"][0, k]])
        np.testing.assert_allclose(action, applied, rtol=1e-4, atol=1e-4)
        obs, _, _, _, _ = env.step(applied)  # the loop's own float64 action
        np.testing.assert_allclose(obs[3:], applied, rtol=1e-6)  # the previous action


def test_drl_loop_is_batched_and_saturated():
    net = random_net(np.random.default_rng(1))
    starts = [[3.0, 11.0], [4.5, 12.2], [5.0, 13.0]]
    out = drl_outputs(net, starts)
    one = drl_outputs(net, starts[1:2])
    for name in apv._ROWS:
        np.testing.assert_array_equal(out[name][1], one[name][0])
    assert np.abs(out["v"]).max() <= 6.0 and np.abs(out["delta"]).max() <= 0.785
    # Outside the action box the plant block saturates (+-6.5 m/s, +-pi/4).
    assert apv.saturate(np.array([9.0, -1.0]), P.u_max()) == (6.5, -np.pi / 4)


@pytest.mark.parametrize("agent_id", ["apv-ddpg", "apv-td3"])
def test_drl_entry_shares_inputs_outputs_and_specs_with_apv_t(monkeypatch, agent_id):
    net = random_net(np.random.default_rng(2))
    monkeypatch.setattr(apv, "load_agent", lambda agent_id: (net, {"id": agent_id}))
    bench = apv._drl_factory(agent_id)()
    reference = apv.make_apv_t()
    assert bench.id == agent_id and bench.system.name == agent_id
    assert dict(bench.spec_texts) == dict(reference.spec_texts)
    assert bench.inputs.names == reference.inputs.names
    assert bench.system.outputs == reference.system.outputs
    theta = np.array([[3.2, 12.8], [4.0, 12.0]])
    trace = bench.system.simulate(bench.inputs.signals(theta, bench.system.times))
    out = drl_outputs(net, theta)
    for name in apv._ROWS:
        np.testing.assert_array_equal(trace[name], out[name])
    np.testing.assert_allclose(trace["y_error"], np.abs(out["y_ref"] - out["y"]))
    assert np.isfinite(robustness(bench.spec("S1-rq2"), trace)).all()
