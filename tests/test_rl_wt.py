"""WT DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlfalsify.stl import robustness
from stlfalsify.systems import wt
from stlfalsify.systems.controllers.mlp import POST_UNSCALE, RELU, TANH, make_mlp, mlp_act_batch

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.envs.wt import ACTION_HIGH, ACTION_LOW, reward  # noqa: E402

P = wt.drl_params()
RPM = 30.0 / math.pi


def random_net(rng, hidden=(64, 32), box=(ACTION_LOW, ACTION_HIGH)):
    """A random torque policy of the card's sizes on the 4 observations, normalised so that
    the speed (~120 rad/s), the pitch (deg) and the errors all move the output; its action
    box ``box`` as exported from the environment (float32 bounds)."""
    dims = (4, *hidden, 1)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [TANH]
    return make_mlp(
        layers,
        acts,
        low=[float(np.float32(box[0]))],
        high=[float(np.float32(box[1]))],
        post=POST_UNSCALE,
        obs_mean=np.array([120.0, 5.0, 0.0, 0.0]),
        obs_inv_std=np.array([0.3, 0.3, 0.3, 1.0]),
    )


def drl_outputs(net, wind, params=P):
    """The compiled DRL loop's outputs for wind ``(B, n)`` on the grid."""
    x0, mem0 = wt.initial_state(params)
    every = round(params.agent_ts / params.dt)
    out = wt._simulate_batch_drl(
        wind, x0, mem0, wt._param_array(params), wt.CP_COEFFS, wt.CT_COEFFS, params.dt,
        params.substeps, params.interpolate_wind, net, every,
        *wt.action_map(net.low[0], net.high[0]),
    )  # fmt: skip
    return dict(zip(wt.OUTPUTS[: wt._N_BASE], out, strict=True))


def test_env_passes_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("wt"), skip_render_check=True)


def test_reward_follows_the_card():
    assert reward(12.1, 5.0, 0.0) == 2.0
    assert reward(14.31, 5.0, 0.0) == -4.0 and reward(12.0, 14.21, 0.0) == -4.0
    assert reward(14.3, 14.2, -4.5) == pytest.approx(2.0 - math.tanh(1.0))  # strict >
    assert reward(15.0, 15.0, 100.0) == pytest.approx(-11.0, abs=1e-12)


def test_env_reset_observation_action_and_plumbing():
    env = make_env("wt")
    assert env.ts == 0.1 and env.max_steps == 6300 and env.params.pitch_cap == 0.24
    assert env.action_space.low[0] == np.float32(21.0)
    assert env.action_space.high[0] == np.float32(47.40291)
    obs, _ = env.reset(seed=0)
    wg0 = P.omega0 / P.gear_ratio  # parameter-file ICs, unit delays 0
    assert obs.tolist() == pytest.approx([wg0, 0.0, wg0 - P.omega_g_rated, 0.0], rel=1e-6)
    # the training wind: U[8, 16] levels every 60 s from t = 0, redrawn per episode
    wind = env._wind
    assert wind.size == 6301 and 8.0 <= wind.min() and wind.max() <= 16.0
    assert np.unique(wind).size == 11 and np.all(wind[:600] == wind[0])
    env.reset(seed=1)
    assert not np.array_equal(env._wind, wind)
    # the action (kN m) x 1000 through the 15 000 N m/s rate limiter (IC 0), clipped to the box
    env.reset(seed=0, options={"wind": 12.0})
    torques = [env.step(np.array([100.0], dtype=np.float32))[4]["Mg"] for _ in range(40)]
    assert torques[:3] == [0.0, 1500.0, 3000.0]
    assert max(torques) == pytest.approx(1000.0 * np.float32(47.40291))


def test_env_termination_and_truncation_follow_the_card():
    env = make_env("wt")
    env.reset(seed=0, options={"wind": 12.0})
    env._x[wt.X_OM] = 15.5 / RPM  # over-speed before t = 180 s: not done
    assert not env.step(np.array([21.0], dtype=np.float32))[2]
    env._k = 1800  # the step ends at t = 180.1 s > time_tol
    env._x[wt.X_OM] = 15.5 / RPM
    _, r, term, _, _ = env.step(np.array([21.0], dtype=np.float32))
    assert term and r < -3.0  # Omega > 14.3 rpm: -5 + 1 - tanh(...)
    env.reset(seed=0, options={"wind": 12.0})
    env._x[wt.X_OM] = 4.9 / RPM  # a stall ends the episode at any time (added, see module)
    assert env.step(np.array([21.0], dtype=np.float32))[2]
    env.reset(seed=0, options={"wind": 16.0})
    steps, total = 0, 0.0
    while True:
        steps += 1
        _, r, term, trunc, _ = env.step(np.array([21.0], dtype=np.float32))
        total += r
        if term or trunc:
            break
    assert trunc and not term and steps == 6300  # 630 s at Ts = 0.1
    assert 0 < total <= 2.0 * 6300


def test_action_map_follows_the_card_and_normalises():
    assert wt.action_map(21.0, float(np.float32(47.40291))) == (0.0, 1000.0)  # gain x1000
    offset, gain = wt.action_map(-1.0, 1.0)
    assert offset - gain == pytest.approx(21_000) and offset + gain == pytest.approx(47_402.91)
    env = make_env("wt", normalize_action=True)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    env.reset(seed=0, options={"wind": 12.0})
    torques = [env.step(np.array([1.0], dtype=np.float32))[4]["Mg"] for _ in range(40)]
    assert torques[:2] == [0.0, 1500.0] and max(torques) == pytest.approx(47_402.91)


@pytest.mark.parametrize("normalize", [False, True])
def test_compiled_loop_matches_the_environment_step_by_step(normalize):
    rng = np.random.default_rng(1)
    net = random_net(rng, box=(-1.0, 1.0) if normalize else (ACTION_LOW, ACTION_HIGH))
    n = 1501
    wind = np.repeat(rng.uniform(8, 16, 9), 170)[:n]
    out = drl_outputs(net, wind[None])
    env = make_env("wt", horizon=150.0, normalize_action=normalize)
    obs, _ = env.reset(seed=0, options={"wind": wind})
    theta_prev = theta_d_prev = 0.0
    for k in range(n - 1):
        want = [out["omega_g"][0, k] / RPM, theta_prev, 0.0, theta_prev - theta_d_prev]
        want[2] = want[0] - P.omega_g_rated
        assert obs.tolist() == pytest.approx(want, rel=1e-6, abs=1e-5)
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        obs, _, term, trunc, info = env.step(action.astype(np.float32))
        assert info["Mg"] == pytest.approx(out["Mg"][0, k], rel=1e-5, abs=1e-2)
        theta_prev, theta_d_prev = out["theta"][0, k], out["theta_d"][0, k]
        assert not term
    assert trunc
    mg = out["Mg"][0]
    assert 21_000 < mg[-1] and np.std(mg[200:]) > 100  # the policy acts (neither stuck nor off)


def test_drl_loop_is_batched_rate_limited_and_pitch_capped():
    rng = np.random.default_rng(1)
    net = random_net(rng)
    levels = np.vstack([[8.0] + [16.0] * 8, rng.uniform(8, 16, (2, 9))])
    wind = np.repeat(levels, 700, axis=1)[:, :6301]
    out = drl_outputs(net, wind)
    one = drl_outputs(net, wind[1:2])
    for name in out:
        np.testing.assert_array_equal(out[name][1], one[name][0], err_msg=name)
    assert np.abs(np.diff(out["Mg"], axis=1)).max() <= 1500.0 * (1 + 1e-9)
    assert out["theta_d"].max() <= math.degrees(wt.DRL_PITCH_CAP) + 1e-9
    assert np.all(np.isin(out["region"], [1.0, 1.5, 2.0, 2.5, 3.0]))


def test_drl_entry_shares_inputs_and_specs_with_wt_t(monkeypatch):
    net = random_net(np.random.default_rng(2))
    monkeypatch.setattr(wt, "load_agent", lambda agent_id: (net, {"id": agent_id}))
    bench = wt._drl_factory("wt-ddpg")()
    reference = wt.make_wt_t()
    assert bench.id == "wt-ddpg" and bench.system.name == "wt-ddpg"
    assert bench.params.pitch_cap == wt.DRL_PITCH_CAP
    assert dict(bench.spec_texts) == dict(reference.spec_texts)
    assert bench.inputs.names == reference.inputs.names
    theta = np.random.default_rng(0).uniform(8, 16, (2, 9))
    u = bench.inputs.signals(theta, bench.system.times)
    trace = bench.system.simulate(u)
    out = drl_outputs(net, np.ascontiguousarray(u[:, :, 0]))
    for name, values in out.items():
        np.testing.assert_array_equal(trace[name], values)
    np.testing.assert_array_equal(trace["Out6"], out["theta"])
    for name in bench.specs:
        assert np.isfinite(robustness(bench.spec(name), trace)).all(), name
    with pytest.raises(ValueError, match="agent"):
        wt._drl_factory("wt-ppo")(torque_controller="discon")
