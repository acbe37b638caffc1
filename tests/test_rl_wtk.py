"""WTK DRL: the environment against the card, the compiled loop against the environment."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.systems import wtk
from stlfalsify.systems.controllers.mlp import POST_UNSCALE, RELU, TANH, make_mlp

gym = pytest.importorskip("gymnasium")

from stlfalsify.rl.envs import make_env  # noqa: E402


def random_net(rng, n_obs=3, hidden=(8, 4), n_act=1, high=50.0):
    dims = (n_obs, *hidden, n_act)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o))
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [TANH]
    return make_mlp(layers, acts, low=[-high], high=[high], post=POST_UNSCALE)


def test_env_passes_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("wtk"), skip_render_check=True)


def test_env_reward_termination_and_reset_follow_the_card():
    env = make_env("wtk")
    h0 = [env.reset(seed=s)[0][2] for s in range(300)]
    assert 0 < min(h0) and max(h0) < 20
    assert abs(np.mean(h0) - 10) < 0.5 and abs(np.std(h0) - 3) < 0.4
    obs, _ = env.reset(seed=0, options={"h0": 10.0, "reference": [10.05]})
    assert obs.tolist() == pytest.approx([0.0, 0.05, 10.0])
    v_hold = 0.1 / 0.25 * np.sqrt(10.0)  # inflow that holds H = 10 (dH/dt = 0)
    obs, r, term, trunc, _ = env.step(np.array([v_hold], dtype=np.float32))
    assert r == 10.0 and not term and not trunc  # |e| = 0.05 < 0.1
    assert obs[0] == pytest.approx(0.1 * 0.05)  # I after one Forward-Euler step
    env.reset(seed=0, options={"h0": 19.9, "reference": [15.0]})
    _, r, term, _, _ = env.step(np.array([50.0], dtype=np.float32))
    assert term and r == -1.0 - 100.0  # overflow: |e| >= 0.1 and isdone
    env.reset(seed=0, options={"h0": 5.0})
    steps = 0
    while True:
        steps += 1
        _, _, term, trunc, _ = env.step(np.array([v_hold], dtype=np.float32))
        if term or trunc:
            break
    assert trunc and steps == 300  # 30 s at Ts = 0.1


def test_compiled_loop_matches_the_environment_step_by_step():
    rng = np.random.default_rng(3)
    net = random_net(rng)
    p = wtk.WTKParams()
    n = 241
    ref = np.repeat(rng.uniform(0, 20, 4), 61)[:n]
    out = wtk._simulate_batch_drl(
        ref[None], p.h0, p.b_over_area, p.a_over_area, net, 0.1, 1, 0.1, 1
    )
    env = make_env("wtk", horizon=24.0)
    obs, _ = env.reset(seed=0, options={"h0": p.h0, "reference": ref})
    from stlfalsify.systems.controllers.mlp import mlp_act_batch

    for k in range(n - 1):
        assert obs[2] == pytest.approx(out[0, 0, k], rel=1e-6, abs=1e-6)
        assert obs[1] == pytest.approx(out[1, 0, k], rel=1e-6, abs=1e-6)
        action = mlp_act_batch(net, obs[None].astype(np.float64))[0]
        assert action[0] == pytest.approx(out[3, 0, k], rel=1e-5, abs=1e-5)
        obs, _, term, _, _ = env.step(action.astype(np.float32))
        if term:
            break
