"""Train a benchmark's DRL agent with Stable-Baselines3, resumably, and export it.

``train("wtk-ddpg", out="runs/wtk-ddpg", seed=0)`` (CLI: ``stlfalsify train wtk --algo
ddpg --seed 0 --out runs/wtk-ddpg``) does, in ``out``:

1. builds the recipe's environment (:mod:`stlfalsify.rl.recipes`), wrapped in SB3's
   ``Monitor`` (``train.monitor.csv``: one row per finished episode);
2. resumes from the newest checkpoint in ``out/checkpoints`` when there is one (model and,
   for off-policy algorithms, the replay buffer), else creates the model with ``seed``;
3. trains until ``steps`` environment steps in total (or until the recipe's average-reward
   stop criterion holds), writing a checkpoint every
   ``checkpoint_every`` steps, with a progress bar (steps, episodes, mean reward of the last
   20 episodes);
4. saves ``model.zip``, the episode reward curve ``rewards.csv`` / ``rewards.png`` (the PNG
   when matplotlib is installed), and exports the deterministic policy to ``<id>.npz`` /
   ``<id>.json`` (:mod:`stlfalsify.systems.agents`); ``install=True`` also writes them to the
   package's weights folder.

Reproducibility: one run from scratch is reproducible from its seed (torch is limited to one
thread; SB3 seeds torch, numpy and the environment). A resumed run continues from the saved
model and replay buffer, but the random generators restart from the checkpoint's seed
state, so it is close to, not bit-identical with, an uninterrupted run; the sidecar records
whether a run was resumed.
"""

from __future__ import annotations

import contextlib
import csv
import json
import platform
import re
import shlex
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from stlfalsify.rl.envs import make_env
from stlfalsify.rl.export import check_observations, policy_to_mlp, torch_actions
from stlfalsify.rl.recipes import Recipe, get_recipe
from stlfalsify.systems.agents import WEIGHTS_DIR, save_agent

_ALGOS: dict[str, type[BaseAlgorithm]] = {
    "ddpg": DDPG,
    "td3": TD3,
    "sac": SAC,
    "ppo": PPO,
    "a2c": A2C,
}
_ACTIVATIONS = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}
_CHECKPOINT = re.compile(r"model_(\d+)_steps\.zip$")


@dataclass(frozen=True)
class TrainingResult:
    """What :func:`train` produced: the exported ``.npz`` path, total steps, episodes, the
    training wall time (s, all invocations of a resumed run together) and the final mean
    episode reward (deterministic policy, ``eval_episodes`` episodes)."""

    agent_path: Path
    steps: int
    episodes: int
    wall_time_s: float
    final_mean_reward: float


def _policy_kwargs(recipe: Recipe) -> dict[str, Any]:
    spec = dict(recipe.policy)
    kwargs: dict[str, Any] = {}
    if "activation" in spec:
        kwargs["activation_fn"] = _ACTIVATIONS[spec.pop("activation")]
    if "weight_decay" in spec:
        kwargs["optimizer_kwargs"] = {"weight_decay": spec.pop("weight_decay")}
    kwargs.update(spec)
    return kwargs


def _action_noise(recipe: Recipe, n_act: int, dt: float) -> Any:
    """The recipe's exploration noise; an Ornstein-Uhlenbeck process steps at the agent's
    sample time ``dt`` (s), as MATLAB's OU model does (SB3's default is 0.01)."""
    if recipe.noise is None:
        return None
    kind, sigma = recipe.noise
    sigmas = np.asarray(sigma, dtype=np.float64) * np.ones(n_act)
    if kind == "ou":
        return OrnsteinUhlenbeckActionNoise(mean=np.zeros(n_act), sigma=sigmas, dt=dt)
    return NormalActionNoise(mean=np.zeros(n_act), sigma=sigmas)


class ScaledObservation(gym.ObservationWrapper):
    """``(o - offset) / scale`` per observation element (a recipe's fixed scaling)."""

    def __init__(self, env: gym.Env, offset: Any, scale: Any) -> None:
        super().__init__(env)
        self.offset = np.asarray(offset, dtype=np.float64)
        self.scale = np.asarray(scale, dtype=np.float64)
        shape = env.observation_space.shape
        if self.offset.shape != shape or self.scale.shape != shape or np.any(self.scale <= 0):
            raise ValueError(f"obs_offset / obs_scale must have shape {shape}, scale > 0")
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)

    def observation(self, observation: Any) -> Any:
        return ((np.asarray(observation, np.float64) - self.offset) / self.scale).astype(np.float32)


class EndOnNonFinite(gym.Wrapper):
    """Ends the episode at a step whose observation or reward is not finite.

    A diverging estimator or plant (CSTR's EKF under bang-bang coolant commands) would
    otherwise put NaN into the replay buffer, and one NaN transition turns every network
    weight into NaN (``0 * NaN`` is NaN even in a terminal target). Such a step is returned
    as terminated, with the last finite observation, and its reward if finite, else the
    lowest reward seen so far (0 before any); ``info["nonfinite"]`` is set and
    :attr:`nonfinite_steps` counts them.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.nonfinite_steps = 0
        self._last_obs: Any = None
        self._lowest_reward = np.inf

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._last_obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if np.all(np.isfinite(obs)) and np.isfinite(reward):
            self._last_obs = obs
            self._lowest_reward = min(self._lowest_reward, float(reward))
            return obs, reward, terminated, truncated, info
        self.nonfinite_steps += 1
        if not np.isfinite(reward):
            reward = self._lowest_reward if np.isfinite(self._lowest_reward) else 0.0
        return self._last_obs, float(reward), True, truncated, {**info, "nonfinite": True}


def _nonfinite_steps(env: gym.Env) -> int:
    """The steps :class:`EndOnNonFinite` ended in ``env``'s wrapper chain (this process)."""
    while not isinstance(env, EndOnNonFinite):
        env = env.env
    return env.nonfinite_steps


def make_training_env(recipe: Recipe) -> gym.Env:
    """The recipe's environment (ending at non-finite steps, :class:`EndOnNonFinite`), with
    its observation scaling when it has one."""
    env = EndOnNonFinite(make_env(recipe.system, **recipe.env_options))
    if recipe.obs_offset is None and recipe.obs_scale is None:
        return env
    n = env.observation_space.shape[0]
    offset = np.zeros(n) if recipe.obs_offset is None else recipe.obs_offset
    scale = np.ones(n) if recipe.obs_scale is None else recipe.obs_scale
    return ScaledObservation(env, offset, scale)


def _latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    found = [
        (p, int(m.group(1)))
        for p in folder.glob("model_*_steps.zip")
        if (m := _CHECKPOINT.search(p.name))
    ]
    return max(found, key=lambda item: item[1]) if found else None


def build_model(recipe: Recipe, env: Any, seed: int) -> BaseAlgorithm:
    """A fresh SB3 model of ``recipe`` on ``env``."""
    algo = _ALGOS[recipe.algo]
    kwargs = dict(recipe.hyper)
    if issubclass(algo, OffPolicyAlgorithm):
        dt = float(env.unwrapped.ts)
        kwargs["action_noise"] = _action_noise(recipe, env.action_space.shape[0], dt)
    return algo(
        "MlpPolicy", env, policy_kwargs=_policy_kwargs(recipe), seed=seed, verbose=0, **kwargs
    )


_WALL_TIME = "wall_time.json"


class _LatestCheckpoint(CheckpointCallback):
    """SB3's checkpoint callback that keeps only the newest checkpoint (a replay buffer of
    1e6 transitions pickles to tens of MB) and records the training wall time up to it
    (``wall_time.json``: earlier invocations' ``previous_s`` plus this one's since
    ``start``), so a resumed run reports the time of all its invocations."""

    def __init__(self, *args: Any, start: float, previous_s: float, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.start, self.previous_s = start, previous_s

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            super()._on_step()
            newest = self.num_timesteps
            for path in Path(self.save_path).glob("model_*_steps.*"):
                if not path.name.endswith(f"_{newest}_steps{path.suffix}"):
                    path.unlink()
            wall = self.previous_s + time.perf_counter() - self.start
            record = {"steps": newest, "wall_time_s": wall}
            (Path(self.save_path) / _WALL_TIME).write_text(json.dumps(record) + "\n")
        return True


def _set_attributes(env: gym.Env, attributes: dict[str, Any]) -> None:
    """Sets ``attributes`` on the unwrapped ``env`` (a recipe's ``switch_env``); a name the
    environment lacks is an error, not a new attribute."""
    base = env.unwrapped
    for name, value in attributes.items():
        if not hasattr(base, name):
            raise AttributeError(f"{type(base).__name__} has no attribute {name!r}")
        setattr(base, name, value)


class _SwitchEnvironment(BaseCallback):
    """Sets ``attributes`` on the unwrapped training environment once ``step`` training
    steps are done (also when a resumed run starts past it): the recipe's ``switch_env``."""

    def __init__(self, env: gym.Env, step: int, attributes: dict[str, Any]) -> None:
        super().__init__()
        self.env, self.step, self.attributes = env, step, attributes
        self.switched = False

    def _switch_when_due(self) -> None:
        if not self.switched and self.num_timesteps >= self.step:
            _set_attributes(self.env, self.attributes)
            self.switched = True

    def _on_training_start(self) -> None:
        self._switch_when_due()

    def _on_step(self) -> bool:
        self._switch_when_due()
        return True


class _StopOnAverageReward(BaseCallback):
    """Stops training once the mean reward of the last ``window`` finished episodes reaches
    ``threshold`` (MATLAB's ``StopTrainingCriteria = "AverageReward"``)."""

    def __init__(self, threshold: float, window: int) -> None:
        super().__init__()
        self.threshold, self.window = threshold, window

    def _on_step(self) -> bool:
        rewards = [ep["r"] for ep in self.model.ep_info_buffer][-self.window :]
        return not (len(rewards) == self.window and np.mean(rewards) >= self.threshold)


class _RichProgress(BaseCallback):
    """A rich progress bar over the total step budget, with the recent mean reward."""

    def __init__(self, total: int, label: str) -> None:
        super().__init__()
        self.total, self.label = total, label
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:>9.0f}/{task.total:.0f} steps"),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        self._task = None

    def _on_training_start(self) -> None:
        self._progress.start()
        self._task = self._progress.add_task(
            self.label, total=self.total, completed=self.num_timesteps, info=""
        )

    def _on_step(self) -> bool:
        if self.num_timesteps % 200 == 0:
            rewards = [ep["r"] for ep in self.model.ep_info_buffer][-20:]
            info = f"mean reward (20 ep) {np.mean(rewards):.1f}" if rewards else ""
            self._progress.update(self._task, completed=self.num_timesteps, info=info)
        return True

    def _on_training_end(self) -> None:
        self._progress.update(self._task, completed=self.num_timesteps)
        self._progress.stop()


def _write_reward_log(monitor_csv: Path, out: Path) -> list[dict[str, float]]:
    """``rewards.csv`` (episode, steps, reward, length) from the Monitor file, and
    ``rewards.png`` (with a 20-episode moving average) when matplotlib is installed."""
    with monitor_csv.open() as f:
        next(f)  # the Monitor's JSON header line
        rows = list(csv.DictReader(f))
    episodes = []
    steps = 0
    for i, row in enumerate(rows):
        steps += int(row["l"])
        episodes.append(
            {"episode": i + 1, "steps": steps, "reward": float(row["r"]), "length": int(row["l"])}
        )
    with (out / "rewards.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["episode", "steps", "reward", "length"])
        writer.writeheader()
        writer.writerows(episodes)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return episodes
    if episodes:
        r = np.array([e["reward"] for e in episodes])
        window = min(20, r.size)
        avg = np.convolve(r, np.ones(window) / window, mode="valid")
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(np.arange(1, r.size + 1), r, lw=0.5, alpha=0.5, label="episode reward")
        ax.plot(np.arange(window, r.size + 1), avg, lw=1.5, label=f"mean of {window}")
        ax.set_xlabel("episode")
        ax.set_ylabel("reward")
        ax.set_title(out.name)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "rewards.png", dpi=110)
        plt.close(fig)
    return episodes


def evaluate_policy_reward(model: BaseAlgorithm, env: Any, episodes: int, seed: int) -> float:
    """Mean undiscounted episode reward of the deterministic policy over ``episodes``."""
    totals = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        totals.append(total)
    return float(np.mean(totals))


def flushes_denormals() -> bool:
    """Whether torch now computes subnormal float32 values as zero."""
    return bool((torch.tensor([1e-39], dtype=torch.float32) * 1.0).item() == 0.0)


@contextlib.contextmanager
def _flushing_denormals(enabled: bool) -> Iterator[None]:
    """``torch.set_flush_denormal(enabled)`` inside the block, the previous mode after it."""
    previous = flushes_denormals()
    torch.set_flush_denormal(enabled)
    try:
        yield
    finally:
        torch.set_flush_denormal(previous)


def train(
    agent_id: str,
    *,
    out: str | Path,
    seed: int = 0,
    steps: int | None = None,
    checkpoint_every: int = 10_000,
    install: bool = False,
    progress: bool = True,
    eval_episodes: int = 20,
) -> TrainingResult:
    """Train (or resume) ``agent_id`` into ``out`` and export it (see the module docstring)."""
    recipe = get_recipe(agent_id)
    total = recipe.steps if steps is None else int(steps)
    if total < 1:
        raise ValueError(f"steps must be positive, got {total}")
    out = Path(out)
    ckpt_dir = out / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    latest = _latest_checkpoint(ckpt_dir)
    env = Monitor(
        make_training_env(recipe),
        str(out / "train"),
        override_existing=latest is None,
    )
    if latest is None:
        model = build_model(recipe, env, seed)
    else:
        model = _ALGOS[recipe.algo].load(latest[0], env=env)
        buffer = ckpt_dir / f"model_replay_buffer_{latest[1]}_steps.pkl"
        if isinstance(model, OffPolicyAlgorithm) and buffer.exists():
            model.load_replay_buffer(buffer)
    wall_file = ckpt_dir / _WALL_TIME
    previous_s = 0.0
    if latest is not None and wall_file.exists():
        previous_s = float(json.loads(wall_file.read_text())["wall_time_s"])
    start = time.perf_counter()
    remaining = total - model.num_timesteps
    if remaining > 0:
        callbacks = [
            _LatestCheckpoint(
                save_freq=checkpoint_every,
                save_path=str(ckpt_dir),
                name_prefix="model",
                save_replay_buffer=True,
                start=start,
                previous_s=previous_s,
            )
        ]
        if recipe.stop_reward is not None:
            callbacks.append(_StopOnAverageReward(recipe.stop_reward, recipe.stop_window))
        if recipe.switch_env is not None:
            callbacks.append(_SwitchEnvironment(env, *recipe.switch_env))
        if progress:
            callbacks.append(_RichProgress(total, agent_id))
        with _flushing_denormals(recipe.flush_denormal):
            model.learn(
                remaining, callback=CallbackList(callbacks), reset_num_timesteps=latest is None
            )
    wall = previous_s + time.perf_counter() - start
    log = out / "training.json"
    model.save(out / "model.zip")
    env.close()
    episodes = _write_reward_log(out / "train.monitor.csv", out)
    eval_env = make_training_env(recipe)
    switch = recipe.switch_env
    if switch is not None and model.num_timesteps >= switch[0]:  # the curriculum's last stage
        _set_attributes(eval_env, switch[1])
    final_reward = evaluate_policy_reward(model, eval_env, eval_episodes, seed=10_000 + seed)
    table = getattr(eval_env.unwrapped, "action_table", None)
    net = policy_to_mlp(model, table)
    obs = check_observations(model, eval_env, seed=seed)  # in the networks' (scaled) units
    raw_obs = obs
    if isinstance(eval_env, ScaledObservation):
        net = net._replace(obs_mean=eval_env.offset, obs_inv_std=1.0 / eval_env.scale)
        raw_obs = obs * eval_env.scale + eval_env.offset
    metadata = {
        "id": agent_id,
        "algorithm": recipe.algo,
        "system": recipe.system,
        "steps": int(model.num_timesteps),
        "episodes": len(episodes),
        "seed": seed,
        "resumed": latest is not None,
        "final_mean_episode_reward": final_reward,
        "final_mean_episode_reward_episodes": eval_episodes,
        "nonfinite_steps": _nonfinite_steps(env),
        "training_wall_time_s": round(wall, 1),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "command": shlex.join(
            [
                "stlfalsify",
                "train",
                recipe.system,
                "--algo",
                recipe.algo,
                "--steps",
                str(total),
                "--seed",
                str(seed),
                "--out",
                str(out),
            ]
        ),
        "recipe_note": recipe.note,
    }
    targets = [out / agent_id] + ([WEIGHTS_DIR / agent_id] if install else [])
    for target in targets:
        path = save_agent(target, net, metadata, raw_obs, torch_actions(model, obs, table))
    log.write_text(json.dumps(metadata, indent=2) + "\n")
    return TrainingResult(
        agent_path=path,
        steps=int(model.num_timesteps),
        episodes=len(episodes),
        wall_time_s=wall,
        final_mean_reward=final_reward,
    )
