"""Every shipped agent: the compiled network reproduces the torch policy it was exported from
(1000 stored observations, 1e-5), its sidecar is complete, and its closed loop runs."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.systems import list_benchmarks, make
from stlfalsify.systems.agents import WEIGHTS_DIR, available_agents, read_agent
from stlfalsify.systems.controllers.mlp import mlp_act_batch

AGENTS = available_agents()
SIDECAR_KEYS = {
    "algorithm", "steps", "seed", "final_mean_episode_reward", "stable_baselines3", "torch",
    "training_wall_time_s", "command",
}  # fmt: skip


@pytest.mark.parametrize("agent_id", AGENTS)
def test_compiled_policy_matches_torch(agent_id):
    net, meta, check = read_agent(WEIGHTS_DIR / agent_id)
    assert check["obs"].shape == (1000, net.n_obs)
    np.testing.assert_allclose(mlp_act_batch(net, check["obs"]), check["act"], rtol=0, atol=1e-5)
    assert SIDECAR_KEYS <= meta.keys()
    assert meta["command"].startswith("stlfalsify train ")


@pytest.mark.parametrize("agent_id", AGENTS)
def test_agent_closed_loop_is_registered_and_runs(agent_id):
    assert agent_id in list_benchmarks()
    bench = make(agent_id)
    theta = np.random.default_rng(0).uniform(*bench.inputs.bounds.T, size=(3, bench.inputs.dim))
    trace = bench.system.simulate(bench.inputs.signals(theta, bench.system.times))
    for name in trace:
        assert np.isfinite(trace[name]).all(), name
