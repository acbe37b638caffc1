"""ACC DRL: the environment against the card, the compiled loop against the environment, and a
DRL entry built from agent weights."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import acc, agents
from stlfalsify.systems.controllers.mlp import POST_UNSCALE, RELU, TANH, make_mlp, mlp_act_batch

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.recipes import get_recipe  # noqa: E402

CRUISE = {"x0_lead": 70.0, "v0_lead": 25.0, "v_set": 30.0, "u_lead": [0.0]}  # both at 25 m/s
ZERO = np.zeros(1, dtype=np.float32)


def random_net(rng, hidden=(16, 8), low=-3.0, high=2.0, push=0.0):
    """A random tanh-squashed policy on the card's 5 observations; ``push`` biases its output
    (towards ``high`` when positive)."""
    dims = (5, *hidden, 1)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i) / 10.0, rng.normal(size=o) * 0.3)
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    layers[-1][1][:] += push
    acts = [RELU] * len(hidden) + [TANH]
    return make_mlp(layers, acts, low=[low], high=[high], post=POST_UNSCALE)


def test_env_passes_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    for agent in ("acc-ddpg", "acc-td3", "acc-sac"):
        check_env(make_env("acc", **get_recipe(agent).env_options), skip_render_check=True)


def test_reset_randomisation_follows_the_card():
    env = make_env("acc")
    obs = np.array([env.reset(seed=s)[0] for s in range(400)], dtype=np.float64)
    x0_lead = obs[:, 1] + 10.0
    assert set(np.round(x0_lead, 3)) == set(range(61, 101))  # 60 + randi(40)
    np.testing.assert_array_equal(obs[:, 2], 25.0)  # v0_ego
    assert set(np.round(obs[:, 4] + 25.0, 3)) == set(range(21, 36))  # v0_lead = 20 + randi(15)
    assert 20.0 <= obs[:, 0].min() and obs[:, 0].max() < 30.0  # TD3 / SAC: 20 + 10 rand
    assert len(set(obs[:, 0])) == 400
    ddpg = make_env("acc", **get_recipe("acc-ddpg").env_options)
    v_set = {float(ddpg.reset(seed=s)[0][0]) for s in range(300)}
    assert v_set == set(map(float, range(26, 36)))  # 25 + randi(10)


def test_observation_order_and_action_plumbing():
    env = make_env("acc")
    obs, _ = env.reset(seed=0, options=CRUISE)
    assert obs.tolist() == [30.0, 60.0, 25.0, 45.0, 0.0]  # [v_set, d_rel, v_ego, d_safe, v_rel]
    assert env.action_space.low[0] == -3.0 and env.action_space.high[0] == 2.0
    td3 = make_env("acc", **get_recipe("acc-td3").env_options)
    td3.reset(seed=0, options=CRUISE)
    env.reset(seed=0, options=CRUISE)
    obs_td3, *_ = td3.step(np.array([5.0], dtype=np.float32))  # clipped to the (-1, 1) box
    obs, *_ = env.step(np.array([1.0], dtype=np.float32))
    assert obs_td3.tolist() == obs.tolist()
    env.reset(seed=0, options=CRUISE)
    obs_sat, *_ = env.step(np.array([9.0], dtype=np.float32))  # the [-3, 2] saturation
    env.reset(seed=0, options=CRUISE)
    obs_max, *_ = env.step(np.array([2.0], dtype=np.float32))
    assert obs_sat.tolist() == obs_max.tolist() and obs_max[2] > 25.0


def test_reward_r1_as_wired():
    env = make_env("acc")
    env.reset(seed=0, options=CRUISE)
    obs, r, term, trunc, _ = env.step(ZERO)  # nothing moves relative to the other car
    assert obs.tolist() == [30.0, 60.0, 25.0, 45.0, 0.0] and not (term or trunc)
    r0 = 2.0 * np.exp(-0.5)  # far: v_err = v_ego - v_set = -5, M = 0, r_neg = 0, l = 0
    assert r == pytest.approx(r0 - 0.1 * abs(r0 / 10.0))  # l = the reward at t = 0
    _, r_next, *_ = env.step(ZERO)
    assert r_next == pytest.approx(r0 - 0.1 * abs(r / 10.0))  # l = the previous reward
    env.reset(seed=0, options={**CRUISE, "x0_lead": 55.5})  # d_rel = 45.5 < d_safe + 1
    _, r, *_ = env.step(ZERO)
    near = 2.0 - 100.0 * np.tanh(0.5) + 1.0  # v_err = v_ego - min(v_set, v_lead) = 0: M = 1
    assert r == pytest.approx(near - 0.1 * abs(near / 10.0))


def test_reward_r2():
    env = make_env("acc", reward="r2")
    env.reset(seed=0, options=CRUISE)
    _, r, *_ = env.step(ZERO)
    assert r == pytest.approx(np.exp(-((5.0 / 3.0) ** 2)))  # d_rel - d_safe = 15 >= 0.5
    obs, r, *_ = env.step(np.array([-1.0], dtype=np.float32))  # a1 = -1, a2 = 0
    v_err = obs[2] - obs[0]
    expected = np.exp(-((v_err / 3.0) ** 2)) - 0.1 * np.tanh(1.0 / 1.5) - 0.01
    assert r == pytest.approx(expected, abs=1e-6)  # obs is float32
    with pytest.raises(ValueError):
        make_env("acc", reward="r3")


def test_termination_and_episode_length():
    env = make_env("acc")
    env.reset(seed=0, options={**CRUISE, "x0_lead": 44.5})  # d_rel - d_safe = -10.5
    _, _, term, _, _ = env.step(ZERO)
    assert term
    env.reset(seed=0, options={**CRUISE, "x0_lead": 45.5})  # -9.5: not yet
    _, _, term, _, _ = env.step(ZERO)
    assert not term
    slow = make_env("acc", params=acc.ACCParams(v0_ego=0.02))  # v_ego < 0 under full braking
    slow.reset(seed=0, options=CRUISE)
    _, _, term, _, _ = slow.step(np.array([-3.0], dtype=np.float32))
    assert term
    for agent, length in (("acc-ddpg", 200), ("acc-td3", 300), ("acc-sac", 300)):
        env = make_env("acc", **get_recipe(agent).env_options)
        env.reset(seed=0, options=CRUISE)
        steps, done = 0, False
        while not done:
            _, _, term, trunc, _ = env.step(ZERO)
            steps += 1
            done = term or trunc
        assert trunc and not term and steps == length


def test_training_lead_input_changes_every_two_seconds():
    env = make_env("acc")
    obs, _ = env.reset(seed=4, options={"x0_lead": 100.0, "v0_lead": 25.0, "v_set": 25.0})
    v_lead = [obs[4] + obs[2]]
    for _ in range(300):
        obs, _, term, _, _ = env.step(ZERO)
        v_lead.append(obs[4] + obs[2])
        assert not term
    jerk = np.abs(np.diff(np.asarray(v_lead, dtype=np.float64), 3))
    # a new U(-1, 1) level every 20 steps gives a kink in v_lead at k = 20, 40, ...
    kinks = np.flatnonzero(jerk > 1e-3 * jerk.max())
    assert set(kinks // 20 * 20).issubset(range(0, 300, 20))
    assert len(set(kinks // 20)) >= 10


def _lead_commands(rng, n=501, pieces=10):
    return np.repeat(rng.uniform(-1.0, 1.0, pieces), -(-n // pieces))[:n]


@pytest.mark.parametrize("terminate", [True, False])
def test_compiled_loop_matches_the_environment_step_by_step(terminate):
    rng = np.random.default_rng(3)
    p = acc.ACCDRLParams(terminate=terminate)
    a_plant, b_plant = acc.plant_matrices(p)
    x0 = np.array([p.x0_lead, p.v0_lead, 0.0, 0.0, p.x0_ego, p.v0_ego, 0.0])
    consts = np.array([p.v_set, p.t_gap, p.d_default, p.a_min, p.a_max])
    cases = [(random_net(rng), _lead_commands(rng)), (random_net(rng, push=3.0), -np.ones(501))]
    stopped = 0
    for net, u in cases:
        out = acc._simulate_batch_drl(u[None], x0, a_plant, b_plant, net, consts, terminate)
        tr = dict(zip(acc.DRL_OUTPUTS, out[:, 0], strict=True))
        env = make_env("acc", params=p, horizon=50.0)
        obs, _ = env.reset(seed=0, options={"x0_lead": 70.0, "v0_lead": 40.0, "v_set": 30.0,
                                            "u_lead": u})  # fmt: skip
        for k in range(500):
            for i, name in enumerate(("d_rel", "v_ego", "d_safe", "v_rel"), start=1):
                assert obs[i] == pytest.approx(tr[name][k], rel=1e-6, abs=1e-5)
            action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
            assert action[0] == pytest.approx(tr["a_ego"][k], abs=1e-5)
            obs, _, term, _, _ = env.step(action.astype(np.float32))
            assert tr["isdone"][k + 1] == float(term)
            if term:
                break
        if term and terminate:  # the trace repeats the terminal sample
            stopped += 1
            for name in acc.DRL_OUTPUTS:
                np.testing.assert_array_equal(tr[name][k + 1 :], tr[name][k + 1])
    assert stopped == terminate  # the accelerating agent runs into the braking lead


def test_drl_entry_from_agent_weights(tmp_path, monkeypatch):
    rng = np.random.default_rng(7)
    net = random_net(rng, push=3.0)
    obs = rng.normal(size=(4, 5))
    agents.save_agent(
        tmp_path / "acc-ddpg", net, {"algorithm": "ddpg"}, obs, mlp_act_batch(net, obs)
    )
    monkeypatch.setattr(agents, "WEIGHTS_DIR", tmp_path)
    bench = acc._drl_factory("acc-ddpg")()
    reference = acc.make_acc_t()
    assert bench.spec_texts == reference.spec_texts
    assert bench.inputs.names == reference.inputs.names and bench.system.horizon == 50.0
    theta = rng.uniform(-1, 1, (3, 10))
    tr = bench.system.simulate(bench.inputs.signals(theta, bench.system.times))
    assert set(bench.system.outputs) == set(acc.OUTPUTS) - {"qp_status"} | {"isdone"}
    gap = tr["d_rel"] - tr["d_safe"]
    assert (tr["isdone"][:, -1] == 1).all()  # always 2 m/s² into the lead: isdone, frozen
    np.testing.assert_allclose(robustness(bench.spec("S1"), tr), gap.min(axis=1), atol=1e-9)
    rq1 = acc._drl_factory("acc-ddpg")(**acc.RQ1_DRL_SETTINGS)
    tr1 = rq1.system.simulate(rq1.inputs.signals(rng.uniform(-1, 1, (2, 15)), rq1.system.times))
    assert tr1["d_rel"].min() < -1.0  # the evaluation model does not stop: a collision
