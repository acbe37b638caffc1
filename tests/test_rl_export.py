"""Export of every SB3 algorithm's deterministic policy to the compiled MLP (needs torch)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stlfalsify.rl.envs import make_env  # noqa: E402
from stlfalsify.rl.export import check_observations, policy_to_mlp, torch_actions  # noqa: E402
from stlfalsify.rl.recipes import Recipe  # noqa: E402
from stlfalsify.rl.train import (  # noqa: E402
    EndOnNonFinite,
    _flushing_denormals,
    build_model,
    flushes_denormals,
    train,
)
from stlfalsify.systems.agents import read_agent  # noqa: E402
from stlfalsify.systems.controllers.mlp import mlp_act_batch  # noqa: E402

SMALL = {
    "ddpg": dict(learning_starts=50, buffer_size=1000),
    "td3": dict(learning_starts=50, buffer_size=1000),
    "sac": dict(learning_starts=50, buffer_size=1000),
    "ppo": dict(n_steps=64, batch_size=32),
    "a2c": dict(n_steps=8),
}


@pytest.mark.parametrize("algo", sorted(SMALL))
def test_exported_policy_matches_torch(algo):
    recipe = Recipe(
        system="wtk",
        algo=algo,
        steps=200,
        hyper=SMALL[algo],
        policy=dict(activation="tanh", net_arch=[16, 8]),
        noise=("normal", 0.1) if algo in ("ddpg", "td3") else None,
    )
    env = make_env("wtk")
    model = build_model(recipe, env, seed=1)
    model.learn(200)
    net = policy_to_mlp(model)
    obs = check_observations(model, make_env("wtk"), n=300, seed=2)
    reference = torch_actions(model, obs)
    np.testing.assert_allclose(mlp_act_batch(net, obs), reference, rtol=0, atol=1e-5)
    predicted, _ = model.predict(obs.astype(np.float32), deterministic=True)
    np.testing.assert_allclose(mlp_act_batch(net, obs), predicted, rtol=0, atol=1e-3)


def test_train_resumes_from_checkpoint_and_exports(tmp_path, monkeypatch):
    from stlfalsify.rl.envs import wtk

    recipe = Recipe(system="wtk", algo="td3", steps=600, hyper=SMALL["td3"],
                    policy=dict(net_arch=[8]), noise=("normal", 0.1))  # fmt: skip
    monkeypatch.setitem(wtk.RECIPES, "wtk-td3", recipe)
    first = train("wtk-td3", out=tmp_path, steps=300, checkpoint_every=100, progress=False,
                  eval_episodes=2)  # fmt: skip
    assert first.steps == 300
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [
        "model_300_steps.zip",
        "model_replay_buffer_300_steps.pkl",
        "wall_time.json",
    ]
    second = train("wtk-td3", out=tmp_path, steps=600, checkpoint_every=100, progress=False,
                   eval_episodes=2)  # fmt: skip
    assert second.steps == 600
    net, meta, check = read_agent(second.agent_path)
    assert meta["resumed"] and meta["steps"] == 600 and meta["episodes"] == second.episodes
    assert second.wall_time_s > first.wall_time_s  # both invocations counted
    np.testing.assert_allclose(mlp_act_batch(net, check["obs"]), check["act"], atol=1e-5)
    rows = (tmp_path / "rewards.csv").read_text().splitlines()
    assert rows[0] == "episode,steps,reward,length" and len(rows) == second.episodes + 1


def test_average_reward_stop_criterion_ends_training_early(tmp_path, monkeypatch):
    from stlfalsify.rl.envs import wtk

    recipe = Recipe(system="wtk", algo="td3", steps=5000, hyper=SMALL["td3"],
                    policy=dict(net_arch=[8]), noise=("normal", 0.1), stop_reward=-1e9,
                    stop_window=3)  # fmt: skip
    monkeypatch.setitem(wtk.RECIPES, "wtk-td3", recipe)
    result = train("wtk-td3", out=tmp_path, progress=False, eval_episodes=1)
    assert result.episodes == 3 and result.steps < 5000


def test_observation_scaling_is_exported_with_the_network(tmp_path, monkeypatch):
    from stlfalsify.rl.envs import wtk

    recipe = Recipe(system="wtk", algo="ddpg", steps=300, hyper=SMALL["ddpg"],
                    policy=dict(net_arch=[8]), noise=("ou", 0.1),
                    obs_offset=(0.0, 0.0, 10.0), obs_scale=(50.0, 10.0, 5.0))  # fmt: skip
    monkeypatch.setitem(wtk.RECIPES, "wtk-ddpg", recipe)
    result = train("wtk-ddpg", out=tmp_path, progress=False, eval_episodes=1)
    net, _, check = read_agent(result.agent_path)
    np.testing.assert_allclose(net.obs_mean, [0.0, 0.0, 10.0])
    np.testing.assert_allclose(net.obs_inv_std, [1 / 50, 1 / 10, 1 / 5])
    np.testing.assert_allclose(mlp_act_batch(net, check["obs"]), check["act"], atol=1e-5)
    from stable_baselines3 import DDPG

    model = DDPG.load(tmp_path / "model.zip")
    scaled = (check["obs"] - [0.0, 0.0, 10.0]) / [50.0, 10.0, 5.0]
    predicted, _ = model.predict(scaled.astype(np.float32), deterministic=True)
    np.testing.assert_allclose(check["act"], predicted, atol=1e-3)
    assert np.abs(check["obs"][:, 2]).max() > 1.0  # stored in raw units (heights in m)


def test_flushing_denormals_is_scoped_to_the_block():
    assert not flushes_denormals()  # torch's default: subnormals computed exactly
    with _flushing_denormals(True):
        assert flushes_denormals()
        with _flushing_denormals(False):
            assert not flushes_denormals()
        assert flushes_denormals()
    assert not flushes_denormals()


def test_a_flushing_recipe_trains_with_flushing_and_restores_the_mode(tmp_path, monkeypatch):
    import torch
    from stable_baselines3 import TD3

    from stlfalsify.rl.envs import wtk

    seen = []
    learn = TD3.learn

    def spying_learn(self, *args, **kwargs):
        seen.append(flushes_denormals())
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(TD3, "learn", spying_learn)
    recipe = Recipe(system="wtk", algo="td3", steps=100, hyper=SMALL["td3"],
                    policy=dict(net_arch=[8]), noise=("normal", 0.1),
                    flush_denormal=True)  # fmt: skip
    monkeypatch.setitem(wtk.RECIPES, "wtk-td3", recipe)
    train("wtk-td3", out=tmp_path, progress=False, eval_episodes=1)
    assert seen == [True]
    assert not flushes_denormals()
    assert torch.tensor([1e-39]).item() != 0.0


def _episode_lengths(folder):
    rows = (folder / "train.monitor.csv").read_text().splitlines()[2:]
    return [int(row.split(",")[1]) for row in rows]


def test_switch_env_turns_on_apv_termination_at_its_step_also_after_a_resume(tmp_path, monkeypatch):
    from stlfalsify.rl.envs import apv

    recipe = Recipe(system="apv", algo="td3", steps=400, hyper=SMALL["td3"],
                    policy=dict(net_arch=[8]), noise=("normal", 0.1),
                    env_options=dict(terminate=False),
                    switch_env=(240, {"terminate": True}))  # fmt: skip
    monkeypatch.setitem(apv.RECIPES, "apv-td3", recipe)
    train("apv-td3", out=tmp_path, steps=250, checkpoint_every=250, progress=False,
          eval_episodes=1)  # fmt: skip
    first = _episode_lengths(tmp_path)
    assert first[:2] == [120, 120]  # no early termination before step 240
    train("apv-td3", out=tmp_path, steps=400, progress=False, eval_episodes=1)
    after = _episode_lengths(tmp_path)[2:]
    # from step 240 on (and in the resumed run) an untrained policy falls behind the plan
    # and the episode ends early
    assert after and max(after) < 30


class _DivergingEnv(gym.Env):
    """Observation k, reward -k; the observation turns NaN at step 3 (reward inf at 4)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.k += 1
        obs = np.full(1, np.nan if self.k == 3 else self.k, np.float32)
        reward = np.inf if self.k == 4 else -float(self.k)
        return obs, reward, False, False, {}


def test_non_finite_steps_end_the_episode_with_the_last_finite_observation():
    env = EndOnNonFinite(_DivergingEnv())
    env.reset()
    assert env.step(np.zeros(1))[:3] == (1.0, -1.0, False)
    env.step(np.zeros(1))
    obs, reward, terminated, truncated, info = env.step(np.zeros(1))
    assert obs[0] == 2.0 and reward == -3.0 and terminated and info["nonfinite"]
    env.reset()
    for _ in range(3):
        env.step(np.zeros(1))
    obs, reward, terminated, _, _ = env.step(np.zeros(1))  # reward inf: the lowest finite one
    assert obs[0] == 2.0 and reward == -2.0 and terminated
    assert env.nonfinite_steps == 3
