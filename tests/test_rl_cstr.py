"""CSTR DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import cstr
from stlfalsify.systems.controllers.mlp import (
    LINEAR,
    POST_ARGMAX,
    POST_UNSCALE,
    RELU,
    TANH,
    make_mlp,
    mlp_act_batch,
)

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.cstr import reward  # noqa: E402

P = cstr.CSTRParams()
TABLE = np.arange(300.0, 331.0, 2.0)[:, None]


def random_net(rng, hidden=(16, 8), discrete=False):
    """A random policy on the card's 7 observations; inputs scaled so that ``T`` ~ 300 K,
    ``CA`` ~ 5 and the error all move the output."""
    dims = (7, *hidden, 16 if discrete else 1)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [LINEAR if discrete else TANH]
    mean = np.array([340.0, 5.0, 0.0, 5.0, 10.0, 298.15, 0.0])
    inv_std = np.array([0.05, 0.5, 2.0, 0.5, 3.0, 1.0, 2.0])
    if discrete:
        return make_mlp(
            layers, acts, low=[300.0], high=[330.0], post=POST_ARGMAX, table=TABLE,
            obs_mean=mean, obs_inv_std=inv_std,
        )  # fmt: skip
    return make_mlp(
        layers, acts, low=[300.0], high=[500.0], post=POST_UNSCALE,
        obs_mean=mean, obs_inv_std=inv_std,
    )  # fmt: skip


def drl_outputs(net, dist):
    """The compiled DRL loop's outputs for disturbances ``dist`` (B, n)."""
    times = np.arange(dist.shape[1]) * P.dt
    out = cstr._simulate_batch_drl(
        dist, P.reference(times), P.feed(times), P.t_feed, np.array([P.t0, P.ca0]), P.p0,
        P.plant(), P.model(), P.controller(), P.substeps, net, P.regulator_tc0,
        P.regulator_rate,
    )  # fmt: skip
    return dict(zip(cstr.OUTPUTS, out, strict=True))


@pytest.mark.parametrize("discrete", [False, True])
def test_env_passes_gymnasium_checker(discrete):
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("cstr", discrete=discrete), skip_render_check=True)


def test_reward_follows_the_card():
    assert reward(0.0) == pytest.approx(4.0)  # the maximum: 3 - 0 + 1
    e = 1.0
    assert reward(e) == pytest.approx(3 * np.exp(-e) - 2 * np.tanh(e / 1.5) + 1)
    assert reward(1.5) == pytest.approx(3 * np.exp(-1.5) - 2 * np.tanh(1.0))  # no bonus


def test_env_observation_regulator_termination_and_reset():
    env = make_env("cstr")
    assert env.action_space.low[0] == 300.0 and env.action_space.high[0] == 500.0
    obs, _ = env.reset(seed=0, options={"dist": 0.2})
    # x(0|0) after one correction with RC = 8.5698 + 0.2; r, CA_i, T_i; r - RC.
    assert obs[3:].tolist() == pytest.approx([8.5698, 10.0, 298.15, -0.2], abs=1e-5)
    # P0 diagonal: the correction leaves T_hat; CA_hat + dist_hat takes 2/3 of the innovation.
    assert obs[0] == pytest.approx(P.t0) and obs[1] + obs[2] == pytest.approx(8.5698 + 0.4 / 3)
    _, r, term, trunc, info = env.step(np.array([500.0], dtype=np.float32))
    assert info["Tc"] == 305.0 and not term and not trunc  # 300 + 5: the regulator
    _, _, _, _, info = env.step(np.array([300.0], dtype=np.float32))
    assert info["Tc"] == 300.0
    # The reward reads the error after the action (the observation's last element).
    env.reset(seed=0, options={"dist": 0.5})
    for _ in range(100):
        obs, r, term, _, _ = env.step(np.array([300.0], dtype=np.float32))
        assert r == pytest.approx(reward(abs(obs[6])), abs=1e-5) and not term
    # Termination on RC > 10 (a disturbance beyond the range), unless terminate=False.
    for terminate in (True, False):
        env = make_env("cstr", terminate=terminate)
        env.reset(seed=0, options={"dist": 1.5})
        assert env.step(np.array([300.0], dtype=np.float32))[2] == terminate
    # Reset: the disturbance redrawn from U[0, 0.5] every 5 s (7 levels), the state fixed.
    env = make_env("cstr")
    levels = []
    for s in range(50):
        env.reset(seed=s)
        d = env._dist
        assert d.size == 301 and np.all(d[::50][:6] == d[49::50][:6])
        levels.append(d[::50])
    levels = np.concatenate(levels)
    assert 0 <= levels.min() and levels.max() <= 0.5 and abs(levels.mean() - 0.25) < 0.03
    assert all(env.reset(seed=s)[0][0] == np.float32(P.t0) for s in range(3))  # x0 fixed
    steps = 0
    while True:
        steps += 1
        _, _, term, trunc, _ = env.step(np.array([310.0], dtype=np.float32))
        if term or trunc:
            break
    assert trunc and steps == 300  # 30 s at Ts = 0.1


def test_discrete_env_maps_indices_to_the_cards_set():
    env = make_env("cstr", discrete=True)
    assert env.action_space.n == 16 and env.action_table[:, 0].tolist() == list(range(300, 331, 2))
    env.reset(seed=0)
    assert env.step(15)[4]["Tc"] == 305.0  # 330 through the regulator from 300
    assert env.step(0)[4]["Tc"] == 300.0


@pytest.mark.parametrize("discrete", [False, True])
def test_compiled_loop_matches_the_environment_step_by_step(discrete):
    rng = np.random.default_rng(5)
    net = random_net(rng, discrete=discrete)
    n = 301
    dist = np.repeat(rng.uniform(0, 0.5, 7), 50)[None, :n]
    out = drl_outputs(net, dist)
    env = make_env("cstr", discrete=discrete)
    obs, _ = env.reset(seed=0, options={"dist": dist[0]})
    tc_prev = P.regulator_tc0
    for k in range(n - 1):
        expect = [out[name][0, k] for name in ("T_hat", "CA_hat", "dist_hat", "r", "CA_i")]
        np.testing.assert_allclose(obs[:5], expect, rtol=1e-6, atol=1e-6)
        assert obs[6] == pytest.approx(out["r"][0, k] - out["RC"][0, k], abs=1e-6)
        # The agent on the environment's observation, through the regulator, is the
        # loop's Tc (float32 observations: to 1e-3 K, or the same discrete choice).
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0, 0]
        tc = min(max(action, tc_prev - 5.0), tc_prev + 5.0)
        assert tc == pytest.approx(out["Tc"][0, k], abs=1e-3)
        # Drive the environment with the loop's own Tc (float64, inside the regulator's
        # band: passed unchanged), or the same discrete choice, so both integrate the same
        # inputs.
        applied = out["Tc"][0, k]
        obs, _, term, _, info = env.step(
            int(round((action - 300.0) / 2.0)) if discrete else np.array([applied])
        )
        assert info["Tc"] == applied
        tc_prev = applied
        if term:
            break
    # Every spec reads the DRL loop as it reads cstr-t.
    assert set(out) == set(cstr.OUTPUTS)
    np.testing.assert_allclose(out["error"], np.abs(out["r"] - out["RC"]))


def test_drl_loop_is_batched_and_rate_limited():
    rng = np.random.default_rng(1)
    net = random_net(rng)
    dist = rng.uniform(0, 0.5, (4, 7)).repeat(50, axis=1)[:, :301]
    out = drl_outputs(net, dist)
    one = drl_outputs(net, dist[2:3])
    for name in cstr.OUTPUTS:
        np.testing.assert_array_equal(out[name][2], one[name][0])
    tc = np.concatenate([np.full((4, 1), 300.0), out["Tc"]], axis=1)
    assert np.abs(np.diff(tc, axis=1)).max() <= 5.0 + 1e-9 and tc.min() >= 300.0


def test_drl_entry_shares_inputs_and_specs_with_cstr_t(monkeypatch):
    net = random_net(np.random.default_rng(2))
    monkeypatch.setattr(cstr, "load_agent", lambda agent_id: (net, {"id": agent_id}))
    bench = cstr._drl_factory("cstr-td3")(substeps=1)
    reference = cstr.make_cstr_t()
    assert bench.id == "cstr-td3" and bench.system.name == "cstr-td3"
    assert dict(bench.spec_texts) == dict(reference.spec_texts)
    assert bench.inputs.names == reference.inputs.names
    theta = np.random.default_rng(0).uniform(0, 0.5, (2, 6))
    u = bench.inputs.signals(theta, bench.system.times)
    trace = bench.system.simulate(u)
    out = drl_outputs(net, np.ascontiguousarray(u[:, :, 0]))
    for name in cstr.OUTPUTS:
        np.testing.assert_array_equal(trace[name], out[name])
    assert np.isfinite(robustness(bench.spec("S1"), trace)).all()
