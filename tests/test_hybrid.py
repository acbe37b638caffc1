"""RQ3 hybrids: the switching rules on hand-made signals, and the ACC, CSTR, WTK and AFC hybrid
loops against their two controllers (random networks stand in for the agents that do not ship)."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.systems import acc, afc, agents, cstr, wtk
from stlfalsify.systems.controllers import hybrid
from stlfalsify.systems.controllers.hybrid import (
    AVERAGE,
    HYBRID_VARIANTS,
    RANDOM,
    SCENARIO,
    SwitchRule,
    simulation_seeds,
    switch_rule,
    switch_weight,
)
from stlfalsify.systems.controllers.mlp import (
    POST_UNSCALE,
    RELU,
    TANH,
    make_mlp,
    mlp_act_batch,
)
from stlfalsify.systems.registry import list_benchmarks

ALWAYS_A, NEVER_A = -1e9, 1e9  # scenario thresholds: the signal is always / never above


def random_net(rng, n_obs, low, high, mean=None, inv_std=None, hidden=(8, 4)):
    """A random tanh-squashed policy with the action box ``[low, high]``."""
    dims = (n_obs, *hidden, 1)
    layers = [
        (rng.normal(size=(o, i)) / np.sqrt(i), rng.normal(size=o) * 0.3)
        for i, o in zip(dims[:-1], dims[1:], strict=True)
    ]
    acts = [RELU] * len(hidden) + [TANH]
    return make_mlp(
        layers, acts, low=[low], high=[high], post=POST_UNSCALE, obs_mean=mean, obs_inv_std=inv_std
    )


def acc_net(rng):
    return random_net(
        rng, 5, -3.0, 2.0, mean=[30, 50, 25, 45, 0], inv_std=[0.1, 0.05, 0.1, 0.05, 0.2]
    )


def cstr_net(rng):
    mean = [340.0, 5.0, 0.0, 5.0, 10.0, 298.15, 0.0]
    inv_std = [0.05, 0.5, 2.0, 0.5, 3.0, 1.0, 2.0]
    return random_net(rng, 7, 300.0, 500.0, mean=mean, inv_std=inv_std)


def wtk_net(rng):
    return random_net(rng, 3, -50.0, 50.0, inv_std=[0.2, 1.0, 0.2])


def seeds_for(u2d, seed=0, per_simulation=False):
    return simulation_seeds(u2d[:, :, None], seed, per_simulation)


# -- the rules ----------------------------------------------------------------------------


def test_scenario_rule_on_hand_made_signals():
    signal = np.array([-1.0, 0.0, 0.1, 0.1 + 1e-12, 5.0, np.nan])
    strict = SwitchRule(SCENARIO, 1, 0.1, False)
    inclusive = SwitchRule(SCENARIO, 1, 0.1, True)
    got = [switch_weight(strict, np.uint64(0), k, s) for k, s in enumerate(signal)]
    assert got == [0.0, 0.0, 0.0, 1.0, 1.0, 0.0]  # the threshold itself: not above
    got = [switch_weight(inclusive, np.uint64(0), k, s) for k, s in enumerate(signal)]
    assert got == [0.0, 0.0, 1.0, 1.0, 1.0, 0.0]  # >=: the threshold itself counts
    assert hybrid.scenario_gate(-0.05, -0.12, False)  # "A when mu < 0.12" as -mu > -0.12
    assert not hybrid.scenario_gate(-0.2, -0.12, False)


def test_average_rule_and_blend():
    rule = SwitchRule(AVERAGE, 1, 0.0, False)
    assert {switch_weight(rule, np.uint64(3), k, float(k)) for k in range(50)} == {0.5}
    a, b = 0.1, 0.7
    assert hybrid.blend(0.5, a, b) == (a + b) / 2
    assert hybrid.blend(1.0, a, np.nan) == a and hybrid.blend(0.0, np.inf, b) == b


def test_random_rule_is_a_held_fair_gaussian_coin():
    seed = np.uint64(12345)
    draws = np.array([hybrid.counter_normal(seed, j) for j in range(20000)])
    assert abs(draws.mean()) < 0.03 and abs(draws.std() - 1.0) < 0.03
    assert abs((draws > 0).mean() - 0.5) < 0.02
    again = np.array([hybrid.counter_normal(seed, j) for j in range(20000)])
    np.testing.assert_array_equal(draws, again)  # a pure function of (seed, counter)
    other = np.array([hybrid.counter_normal(np.uint64(12346), j) for j in range(200)])
    assert not np.array_equal(draws[:200], other)
    rule = SwitchRule(RANDOM, 10, 0.0, False)
    w = np.array([switch_weight(rule, seed, k, 0.0) for k in range(2000)])
    np.testing.assert_array_equal(w, np.repeat(draws[:200] > 0, 10))  # draw k // 10, held
    assert {0.0, 1.0} == set(w)


def test_switch_rule_from_variant():
    assert switch_rule("hr0.1", 0.1, 0.0, False).hold == 1
    assert switch_rule("hr1", 0.1, 0.0, False).hold == 10
    assert switch_rule("hs", 0.1, 5.0, True) == SwitchRule(SCENARIO, 1, 5.0, True)
    assert switch_rule("ha", 0.1, 0.0, False).mode == AVERAGE
    assert set(HYBRID_VARIANTS) == {"hs", "hr0.1", "hr1", "ha"}
    with pytest.raises(ValueError, match="multiple"):
        switch_rule("hr0.1", 0.3, 0.0, False)
    with pytest.raises(ValueError, match="unknown"):
        switch_rule("hx", 0.1, 0.0, False)
    for bad in (-1, 2**64, 1.5, True):
        with pytest.raises(ValueError, match="switch_seed"):
            hybrid.check_switch_seed(bad, "x")


def test_simulation_seeds():
    rng = np.random.default_rng(0)
    u = rng.uniform(size=(4, 7, 2))
    np.testing.assert_array_equal(simulation_seeds(u, 9, False), [9] * 4)
    s = simulation_seeds(u, 9, True)
    assert s.dtype == np.uint64 and len(set(s.tolist())) == 4
    np.testing.assert_array_equal(simulation_seeds(u[2:3], 9, True), s[2:3])  # per row
    assert simulation_seeds(u[::-1].copy(), 9, True).tolist() == s[::-1].tolist()
    assert not set(simulation_seeds(u, 10, True).tolist()) & set(s.tolist())
    # BLAKE2b of the float64 bytes: stable across processes and platforms.
    assert simulation_seeds(np.zeros((1, 3, 1)), 0, True)[0] == 2725266657800417060


# -- ACC ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def acc_setup():
    p = acc.ACCHybridParams(horizon=20.0)
    loop = acc.AdaptiveCruiseControl(p)
    consts = np.array([p.v_set, p.t_gap, p.d_default, p.a_min, p.a_max])
    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-1, 1, (3, 4)), 50, axis=1)
    u = np.concatenate([u, u[:, -1:]], axis=1)  # 201 samples
    return p, loop, consts, acc_net(rng), u


def acc_hybrid(setup, rule, seeds=None):
    p, loop, consts, net, u = setup
    seeds = seeds_for(u) if seeds is None else seeds
    mpc = (loop.speed_mpc.data, loop.spacing_mpc.data)
    return acc._simulate_batch_hybrid(
        u, loop._x0, loop._a, loop._b, *mpc, consts, p.mpc_horizon, net, rule, seeds
    )


def test_acc_hybrid_always_one_controller_is_that_loop(acc_setup):
    p, loop, consts, net, u = acc_setup
    mpc_only = acc_hybrid(acc_setup, switch_rule("hs", p.dt, ALWAYS_A, False))
    reference = acc._simulate_batch(
        u, loop._x0, loop._a, loop._b, loop.speed_mpc.data, loop.spacing_mpc.data,
        consts[:3], p.mpc_horizon,
    )  # fmt: skip
    np.testing.assert_array_equal(mpc_only[:-1], reference)
    np.testing.assert_array_equal(mpc_only[-1], 1.0)
    drl_only = acc_hybrid(acc_setup, switch_rule("hs", p.dt, NEVER_A, False))
    drl = acc._simulate_batch_drl(u, loop._x0, loop._a, loop._b, net, consts, False)
    n = len(acc.OUTPUTS) - 1  # all but qp_status / isdone
    np.testing.assert_array_equal(drl_only[:n], drl[:n])
    np.testing.assert_array_equal(drl_only[-1], 0.0)


def replay_acc(setup, out, b):
    """Both controllers' commands along the recorded trace ``out[:, b]``: the MPC replayed
    from the recorded plant states with its own previous move, the agent on its observation."""
    p, loop, consts, net, _ = setup
    sig = dict(zip(acc.HYBRID_OUTPUTS, out[:, b], strict=True))
    n = sig["d_rel"].size
    xc, r = np.empty(4), np.empty((p.mpc_horizon, 2))
    r[:, 1] = p.d_default
    no_md = np.zeros((p.mpc_horizon + 1, 0))
    memory = np.zeros(loop.speed_mpc.data.nz + 1, np.int64)
    a_prev = np.zeros(1)
    a_mpc = np.empty(n)
    for k in range(n):
        x = np.array([
            sig["x_lead"][k], sig["v_lead"][k], sig["a_lead"][k], 0.0,
            sig["x_ego"][k], sig["v_ego"][k], sig["a_ego_actual"][k],
        ])  # fmt: skip
        a_prev, _, _ = acc._mpc_act(
            x, loop.speed_mpc.data, loop.spacing_mpc.data, consts, xc, r, no_md, a_prev, memory
        )
        a_mpc[k] = a_prev[0]
    obs = np.stack([np.full(n, p.v_set), sig["d_rel"], sig["v_ego"], sig["d_safe"], sig["v_rel"]])
    a_drl = np.clip(mlp_act_batch(net, obs.T)[:, 0], p.a_min, p.a_max)
    return a_mpc, a_drl


def test_acc_average_is_the_mean_and_the_switch_picks_one(acc_setup):
    p = acc_setup[0]
    out = acc_hybrid(acc_setup, switch_rule("ha", p.dt, 0.0, False))
    a_mpc, a_drl = replay_acc(acc_setup, out, 0)
    assert np.abs(a_mpc - a_drl).max() > 0.1  # the two controllers disagree
    np.testing.assert_allclose(out[5, 0], (a_mpc + a_drl) / 2, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out[-1], 0.5)
    out = acc_hybrid(acc_setup, switch_rule("hr0.1", p.dt, 0.0, False))
    a_mpc, a_drl = replay_acc(acc_setup, out, 1)
    w = out[-1, 1]
    assert set(w) == {0.0, 1.0}
    np.testing.assert_allclose(out[5, 1], np.where(w == 1, a_mpc, a_drl), rtol=0, atol=1e-12)
    out = acc_hybrid(acc_setup, switch_rule("hs", p.dt, p.switch_threshold, False))
    gap = out[0] - out[1]
    np.testing.assert_array_equal(out[-1], np.where(gap > 5.0, 1.0, 0.0))


def test_acc_random_switch_is_a_fixed_sequence_with_its_hold(acc_setup):
    p = acc_setup[0]
    out = acc_hybrid(acc_setup, switch_rule("hr1", p.dt, 0.0, False))
    w = out[-1]
    np.testing.assert_array_equal(w, w[:1].repeat(3, axis=0))  # seed 0 in every simulation
    blocks = w[0, :200].reshape(20, 10)
    np.testing.assert_array_equal(blocks, blocks[:, :1].repeat(10, axis=1))  # held 1 s
    assert len(set(blocks[:, 0])) == 2
    np.testing.assert_array_equal(acc_hybrid(acc_setup, switch_rule("hr1", p.dt, 0.0, False)), out)
    other = acc_hybrid(acc_setup, switch_rule("hr1", p.dt, 0.0, False), np.full(3, 1, np.uint64))
    assert not np.array_equal(other[-1], w)


# -- CSTR ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cstr_setup():
    p = cstr.CSTRHybridParams(horizon=12.0, tc0=298.15)
    loop = cstr.CSTR(p)
    rng = np.random.default_rng(2)
    u = np.repeat(rng.uniform(0, 0.5, (2, 4)), 30, axis=1)
    u = np.concatenate([u, u[:, -1:]], axis=1)  # 121 samples
    return p, loop, cstr_net(rng), u


def cstr_hybrid(setup, rule, seeds=None, tc0=None):
    p, loop, net, u = setup
    seeds = seeds_for(u) if seeds is None else seeds
    return cstr._simulate_batch_hybrid(
        u, loop._r, loop._ca_feed, p.t_feed, loop._x0, p.tc0 if tc0 is None else tc0, p.p0,
        loop._plant, loop._model, loop._ctrl, p.substeps, net, p.regulator_tc0,
        p.regulator_rate, rule, seeds,
    )  # fmt: skip


def test_cstr_hybrid_always_one_controller_is_that_loop(cstr_setup):
    p, loop, net, u = cstr_setup
    nmpc_only = cstr_hybrid(cstr_setup, switch_rule("hs", p.dt, NEVER_A, True))
    reference = loop.simulate(u[:, :, None])  # tc0 = 298.15 as in cstr-t
    for i, name in enumerate(cstr.OUTPUTS):
        np.testing.assert_array_equal(nmpc_only[i], reference[name])
    np.testing.assert_array_equal(nmpc_only[-1], 0.0)
    td3_only = cstr_hybrid(cstr_setup, switch_rule("hs", p.dt, ALWAYS_A, True))
    drl = cstr._simulate_batch_drl(
        u, loop._r, loop._ca_feed, p.t_feed, loop._x0, p.p0, loop._plant, loop._model,
        loop._ctrl, p.substeps, net, p.regulator_tc0, p.regulator_rate,
    )  # fmt: skip
    np.testing.assert_array_equal(td3_only[:-1], drl)
    np.testing.assert_array_equal(td3_only[-1], 1.0)


def replay_cstr(setup, out, b, tc0):
    """Both controllers' ``Tc`` along the recorded trace ``out[:, b]``: the NMPC from the
    recorded EKF estimate with ``last_mv`` the applied ``Tc``, the agent through its regulator."""
    p, loop, net, _ = setup
    sig = dict(zip(cstr.HYBRID_OUTPUTS, out[:, b], strict=True))
    n = sig["Tc"].size
    ctrl, hor = loop._ctrl, p.mpc_horizon
    nm = hor // p.block
    moves, active = np.zeros(nm), np.zeros(nm + 1, np.int64)
    work = np.empty((5, max(hor, nm)))
    g, g_try, sens = np.empty((hor, nm)), np.empty((hor, nm)), np.empty((2, nm))
    tc_mpc, tc_rl = np.empty(n), np.empty(n)
    u_prev, rl_prev = tc0, p.regulator_tc0
    for k in range(n):
        xh = np.array([sig["T_hat"][k], sig["CA_hat"][k], sig["dist_hat"][k]])
        args = (moves, active, loop._model, ctrl, work, g, g_try, sens)
        tc_mpc[k] = cstr._nmpc(xh, sig["r"][k], sig["CA_i"][k], p.t_feed, u_prev, *args)
        obs = np.empty(7)
        cstr.observe(xh, sig["r"][k], sig["CA_i"][k], p.t_feed, sig["RC"][k], obs)
        rl_prev = tc_rl[k] = cstr.regulate(mlp_act_batch(net, obs[None])[0, 0], rl_prev, 5.0)
        u_prev = sig["Tc"][k]
        moves[:-1], moves[-1] = moves[1:].copy(), 0.0
    return tc_mpc, tc_rl


def test_cstr_average_is_the_mean_with_last_mv_from_zero(cstr_setup):
    p = cstr_setup[0]
    out = cstr_hybrid(cstr_setup, switch_rule("ha", p.dt, 0.0, True), tc0=0.0)
    tc_mpc, tc_rl = replay_cstr(cstr_setup, out, 0, 0.0)
    assert tc_mpc[0] == pytest.approx(5.0)  # card §10.3: last_mv = 0, rate-limited first move
    np.testing.assert_allclose(out[5, 0], (tc_mpc + tc_rl) / 2, rtol=0, atol=1e-9)
    out = cstr_hybrid(cstr_setup, switch_rule("hr0.1", p.dt, 0.0, True))
    tc_mpc, tc_rl = replay_cstr(cstr_setup, out, 1, p.tc0)
    w = out[-1, 1]
    assert set(w) == {0.0, 1.0}
    np.testing.assert_allclose(out[5, 1], np.where(w == 1, tc_rl, tc_mpc), rtol=0, atol=1e-9)
    out = cstr_hybrid(cstr_setup, switch_rule("hs", p.dt, 0.1, True))
    np.testing.assert_array_equal(out[-1], np.where(out[0] >= 0.1, 1.0, 0.0))


def test_cstr_random_switch_is_a_fixed_sequence_with_its_hold(cstr_setup):
    p = cstr_setup[0]
    out = cstr_hybrid(cstr_setup, switch_rule("hr1", p.dt, 0.0, True))
    w = out[-1]
    np.testing.assert_array_equal(w[0], w[1])
    blocks = w[0, :120].reshape(12, 10)
    np.testing.assert_array_equal(blocks, blocks[:, :1].repeat(10, axis=1))
    np.testing.assert_array_equal(cstr_hybrid(cstr_setup, switch_rule("hr1", p.dt, 0.0, True)), out)


# -- WTK ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wtk_setup():
    p = wtk.WTKHybridParams()
    rng = np.random.default_rng(3)
    u = np.repeat(rng.uniform(0, 20, (4, 4)), 60, axis=1)
    u = np.concatenate([u, u[:, -1:]], axis=1)  # 241 samples
    return p, wtk_net(rng), wtk_net(rng), u


def wtk_hybrid(setup, rule, seeds=None):
    p, net_a, net_b, u = setup
    seeds = seeds_for(u, 0, True) if seeds is None else seeds
    return wtk._simulate_batch_hybrid(
        u, p.h0, p.b_over_area, p.a_over_area, net_a, net_b, 0.1, 1, 0.1, 1, rule, seeds
    )


def test_wtk_hybrid_always_one_agent_is_that_loop(wtk_setup):
    p, net_a, net_b, u = wtk_setup
    for threshold, net, weight in ((ALWAYS_A, net_a, 1.0), (NEVER_A, net_b, 0.0)):
        out = wtk_hybrid(wtk_setup, switch_rule("hs", p.dt, threshold, False))
        drl = wtk._simulate_batch_drl(u, p.h0, p.b_over_area, p.a_over_area, net, 0.1, 1, 0.1, 1)
        np.testing.assert_array_equal(out[:-1], drl)
        np.testing.assert_array_equal(out[-1], weight)


def replay_wtk(setup, out, b):
    """Both agents' inflows on the observations ``[I, e, H]`` of the recorded trace."""
    _, net_a, net_b, _ = setup
    e, h = out[1, b], out[0, b]
    integral = np.zeros_like(e)
    for k in range(1, e.size):
        integral[k] = integral[k - 1] + 0.1 * e[k - 1]
    obs = np.stack([integral, e, h], axis=1)
    return mlp_act_batch(net_a, obs)[:, 0], mlp_act_batch(net_b, obs)[:, 0]


def test_wtk_average_is_the_mean_and_the_scenario_rule(wtk_setup):
    p = wtk_setup[0]
    out = wtk_hybrid(wtk_setup, switch_rule("ha", p.dt, 0.0, False))
    for b in range(2):
        v_a, v_b = replay_wtk(wtk_setup, out, b)
        assert np.abs(v_a - v_b).max() > 1.0
        np.testing.assert_allclose(out[3, b], (v_a + v_b) / 2, rtol=1e-12, atol=1e-12)
    out = wtk_hybrid(wtk_setup, switch_rule("hs", p.dt, 0.1, False))
    np.testing.assert_array_equal(out[-1], np.where(out[2] > 0.1, 1.0, 0.0))
    v_a, v_b = replay_wtk(wtk_setup, out, 0)
    np.testing.assert_allclose(out[3, 0], np.where(out[-1, 0] == 1, v_a, v_b), rtol=1e-12)


def test_wtk_random_switch_is_redrawn_per_simulation_and_reproducible(wtk_setup):
    p, _, _, u = wtk_setup
    rule = switch_rule("hr1", p.dt, 0.0, False)
    out = wtk_hybrid(wtk_setup, rule)
    w = out[-1]
    assert len({tuple(row) for row in w}) == 4  # a fresh sequence per simulation
    blocks = w[:, :240].reshape(4, 24, 10)
    np.testing.assert_array_equal(blocks, blocks[:, :, :1].repeat(10, axis=2))
    np.testing.assert_array_equal(wtk_hybrid(wtk_setup, rule), out)
    alone = wtk._simulate_batch_hybrid(
        u[2:3], p.h0, p.b_over_area, p.a_over_area, *wtk_setup[1:3], 0.1, 1, 0.1, 1, rule,
        seeds_for(u[2:3], 0, True),
    )  # fmt: skip
    np.testing.assert_array_equal(alone[:, 0], out[:, 2])  # independent of the batch
    reseeded = wtk_hybrid(wtk_setup, rule, seeds_for(u, 1, True))
    assert not np.array_equal(reseeded[-1], w)
    fast = wtk_hybrid(wtk_setup, switch_rule("hr0.1", p.dt, 0.0, False))[-1]
    assert (np.diff(fast, axis=1) != 0).sum() > (np.diff(w, axis=1) != 0).sum()


# -- entries --------------------------------------------------------------------------------


@pytest.fixture
def weights(tmp_path, monkeypatch):
    """Random agents saved as the shipped ``acc-ddpg``, ``cstr-td3``, ``wtk-ddpg``, ``wtk-td3``."""
    rng = np.random.default_rng(4)
    nets = {
        "acc-ddpg": acc_net(rng),
        "cstr-td3": cstr_net(rng),
        "wtk-ddpg": wtk_net(rng),
        "wtk-td3": wtk_net(rng),
    }
    for agent_id, net in nets.items():
        obs = rng.normal(size=(2, net.n_obs))
        agents.save_agent(tmp_path / agent_id, net, {}, obs, mlp_act_batch(net, obs))
    monkeypatch.setattr(agents, "WEIGHTS_DIR", tmp_path)
    return nets


def check_hybrid_entry(factory, variant, reference, short, rng):
    """Assert that the hybrid ``factory(variant)`` shares ``reference``'s (its ``-t``
    entry's) inputs, specs and horizon, adds the ``controller`` output, parses every spec,
    and, built with the overrides ``short``, gives the same trace for the same input
    wherever it sits in a batch. Returns the entry built with its defaults."""
    bench = factory(variant)()
    assert bench.id.endswith("-" + variant) and bench.system.name == bench.id
    assert bench.spec_texts == reference.spec_texts
    assert bench.inputs.names == reference.inputs.names
    assert bench.system.horizon == reference.system.horizon
    assert bench.system.outputs == (*reference.system.outputs, "controller")
    for spec in bench.spec_texts:
        bench.spec(spec)
    short_bench = factory(variant)(**short)
    lo, hi = short_bench.inputs.bounds.T
    theta = lo + rng.uniform(size=(2, short_bench.inputs.dim)) * (hi - lo)
    u = short_bench.inputs.signals(theta, short_bench.system.times)
    tr, again = short_bench.system.simulate(u), short_bench.system.simulate(u[::-1])
    for name in short_bench.system.outputs:
        np.testing.assert_array_equal(tr[name], again[name][::-1])  # same u, same trace
    return bench


@pytest.mark.parametrize("variant", list(HYBRID_VARIANTS))
def test_entries_share_inputs_and_specs_with_t_and_reproduce(weights, variant):
    cases = (
        (acc._hybrid_factory, acc.make_acc_t, {"horizon": 10.0, "control_points": 2}),
        (cstr._hybrid_factory, cstr.make_cstr_t, {"horizon": 5.0}),
        (wtk._hybrid_factory, wtk.make_wtk_t, {}),
    )
    rng = np.random.default_rng(5)
    for factory, make_t, short in cases:
        check_hybrid_entry(factory, variant, make_t(), short, rng)


def test_hybrid_params():
    assert acc.ACCHybridParams().mpc_horizon == 50 and acc.ACCHybridParams().horizon == 50
    assert acc.ACCHybridParams().controller_behavior == 0.5
    assert cstr.CSTRHybridParams().tc0 == 0.0 and cstr.CSTRHybridParams().switch_threshold == 0.1
    assert wtk.WTKHybridParams().switch_per_simulation
    assert not acc.ACCHybridParams().switch_per_simulation
    with pytest.raises(ValueError, match="switch_seed"):
        wtk.WTKHybridParams(switch_seed=-1)


def test_hybrids_register_only_with_their_agents():
    needs = {
        "acc": {acc.HYBRID_AGENT},
        "cstr": {cstr.HYBRID_AGENT},
        "wtk": set(wtk.HYBRID_AGENTS),
    }
    shipped = set(agents.available_agents())
    for system, required in needs.items():
        ids = {f"{system}-{v}" for v in HYBRID_VARIANTS}
        registered = ids & set(list_benchmarks())
        assert registered == (ids if required <= shipped else set())


# -- AFC ----------------------------------------------------------------------------------


def afc_net(rng):
    """A random 6-observation fuel policy on [0.35, 0.55] g/s, around the steady fuel (card §4),
    so that mu crosses the scenario threshold both ways."""
    mean = [105.0, 35.0, 7.0, 14.7, 14.7, 14.7]
    inv_std = [0.1, 0.05, 1.0, 2.0, 1.0, 2.0]
    return random_net(rng, 6, 0.35, 0.55, mean=mean, inv_std=inv_std, hidden=(16, 8))


@pytest.fixture(scope="module")
def afc_setup():
    p = afc.AFCHybridParams()
    rng = np.random.default_rng(6)
    n = 121  # 12 s: the PI closes the loop at 10 s
    pedal = np.repeat(rng.uniform(8.8, 61.1, (3, 4)), 30, axis=1)
    speed = np.repeat(rng.uniform(900, 1100, (3, 4)), 30, axis=1)
    pedal, speed = (np.concatenate([x, x[:, -1:]], axis=1) for x in (pedal, speed))
    assert pedal.shape[1] == n
    return p, afc_net(rng), pedal, speed


def afc_rule(p, variant, threshold=None):
    """The AFC hybrid's rule of ``variant``: ticks of ``controller_ts``, ``-mu^- > -threshold``."""
    threshold = p.switch_threshold if threshold is None else threshold
    return switch_rule(variant, p.controller_ts, -threshold, False)


def afc_hybrid(setup, rule, seeds=None, rows=slice(None)):
    p, net, pedal, speed = setup
    pedal, speed = pedal[rows], speed[rows]
    seeds = seeds_for(pedal) if seeds is None else seeds
    return afc._simulate_batch_hybrid(
        pedal, speed, afc.plant_array(p), afc.controller_array(p), net, p.ticks_per_sample,
        p.ticks_per_agent_sample, p.substeps, rule, seeds,
    )  # fmt: skip


def test_afc_hybrid_always_one_controller_is_that_loop(afc_setup):
    p, net, pedal, speed = afc_setup
    plant, ctrl = afc.plant_array(p), afc.controller_array(p)
    pi_only = afc_hybrid(afc_setup, afc_rule(p, "hs", -ALWAYS_A))  # -mu^- > -1e9: always
    reference = afc._simulate_batch(pedal, speed, plant, ctrl, p.ticks_per_sample, p.substeps)
    np.testing.assert_array_equal(pi_only[:-1], reference)
    np.testing.assert_array_equal(pi_only[-1], 1.0)
    ddpg_only = afc_hybrid(afc_setup, afc_rule(p, "hs", -NEVER_A))
    drl = afc._simulate_batch_drl(
        pedal, speed, plant, ctrl, net, p.ticks_per_sample, p.ticks_per_agent_sample, p.substeps
    )
    np.testing.assert_array_equal(ddpg_only[:-1], drl)
    np.testing.assert_array_equal(ddpg_only[-1], 0.0)
    assert np.abs(reference[8] - drl[8]).max() > 0.05  # the two controllers disagree


def replay_afc(setup, variant, b, seed=0):
    """Simulation ``b`` of the hybrid ``variant`` tick by tick from the shared plant and
    controller functions, the card's rule written out: the PI's fuel while ``mu^- < 0.12``
    (``hs``), when the draw held over the period (0.1 s or 1 s, ``tick // hold``) is
    positive (``hr``), the mean (``ha``). Returns the grid outputs and both controllers' fuel
    at the grid samples."""
    p, net, pedal, speed = setup
    plant, ctrl = afc.plant_array(p), afc.controller_array(p)
    ticks, every, ts = p.ticks_per_sample, p.ticks_per_agent_sample, p.controller_ts
    n = pedal.shape[1]
    hold = {"hr0.1": 10, "hr1": 100}.get(variant, 0)
    h = ts / p.substeps
    size = (n - 1) * ticks * p.substeps + 1
    hist, hleft = np.empty(size), np.empty(size)
    state, z, obs = np.empty(afc.N_STATE), np.empty(afc.N_CTRL), np.empty(afc.N_OBS)
    afc.initial_state(state, z, speed[b, 0], plant, ctrl, h)
    out = np.empty((len(afc.OUTPUTS), 1, n))
    fuel_pi, fuel_rl = np.empty(n * ticks), np.empty(n * ticks)
    for tick in range((n - 1) * ticks + 1):
        k = tick // ticks
        if tick % every == 0:
            afc.observe(state, z, speed[b, k], tick * ts, plant, obs)
            rl = float(np.clip(mlp_act_batch(net, obs[None, :6])[0, 0], 0.13, 1.66))
        fuel_pi[tick], fuel_rl[tick] = z[afc.Z_FCMD], rl  # fuel_inj_tol = 1
        if variant == "ha":
            fuel = (fuel_pi[tick] + rl) / 2
        elif variant == "hs":
            fuel = fuel_pi[tick] if state[afc.S_MUPREV] < 0.12 else rl
        else:
            fuel = fuel_pi[tick] if hybrid.counter_normal(np.uint64(seed), tick // hold) > 0 else rl
        afc.set_fuel(state, hist, fuel)
        if tick % ticks == 0:
            afc._write_outputs(out, 0, k, state, z, hist, fuel, plant)
        if tick < (n - 1) * ticks:
            afc.advance(
                state, z, hist, hleft, pedal[b, k], speed[b, k], fuel, False, 1, tick,
                p.substeps, plant, ctrl,
            )  # fmt: skip
    return out[:, 0], fuel_pi[::ticks], fuel_rl[::ticks]


@pytest.mark.parametrize("variant", ["ha", "hs", "hr0.1", "hr1"])
def test_afc_hybrid_applies_the_cards_rule_at_every_tick(afc_setup, variant):
    p = afc_setup[0]
    out = afc_hybrid(afc_setup, afc_rule(p, variant), rows=slice(0, 1))[:, 0]
    ref, fuel_pi, fuel_rl = replay_afc(afc_setup, variant, 0)
    np.testing.assert_allclose(out[:-1], ref, rtol=1e-12, atol=1e-12)
    w = out[-1]
    fuel = out[8]
    if variant == "ha":
        assert np.abs(fuel_pi - fuel_rl).max() > 0.05
        np.testing.assert_array_equal(w, 0.5)
        np.testing.assert_allclose(fuel, (fuel_pi + fuel_rl) / 2, rtol=1e-12)
    else:
        assert set(w) == {0.0, 1.0}
        np.testing.assert_allclose(fuel, np.where(w == 1, fuel_pi, fuel_rl), rtol=1e-12)


def test_afc_scenario_rule_reads_the_delayed_mu(afc_setup):
    p = afc_setup[0]
    out = afc_hybrid(afc_setup, afc_rule(p, "hs"))
    w, mu = out[-1], out[1]
    assert w[:, 0].tolist() == [1.0] * 3  # mu^- = 0 at t = 0 (Memory IC)
    assert (w == 0).any() and (mu > 0.12).any()
    # mu^- is mu one tick (10 ms) before the grid sample: far from 0.12, mu decides
    clear = np.abs(mu - 0.12) > 0.02
    np.testing.assert_array_equal(w[clear], (mu[clear] < 0.12).astype(float))


def test_afc_random_switch_is_a_fixed_sequence_with_its_hold(afc_setup):
    p = afc_setup[0]
    for variant, hold in (("hr0.1", 1), ("hr1", 10)):  # grid samples per draw
        out = afc_hybrid(afc_setup, afc_rule(p, variant))
        w = out[-1]
        draws = [hybrid.counter_normal(np.uint64(0), k // hold) > 0 for k in range(w.shape[1])]
        np.testing.assert_array_equal(w, np.tile(np.array(draws, float), (3, 1)))  # seed 0
        np.testing.assert_array_equal(afc_hybrid(afc_setup, afc_rule(p, variant)), out)
    blocks = w[0, :120].reshape(12, 10)
    assert len(set(blocks[:, 0])) == 2
    other = afc_hybrid(afc_setup, afc_rule(p, "hr1"), np.full(3, 1, np.uint64))
    assert not np.array_equal(other[-1], w)
    fresh = afc_hybrid(afc_setup, afc_rule(p, "hr1"), seeds_for(afc_setup[2], 0, True))
    assert len({tuple(row) for row in fresh[-1]}) == 3  # switch_per_simulation


def test_afc_hybrid_params_and_entries(tmp_path, monkeypatch):
    p = afc.AFCHybridParams()
    assert p.switch_threshold == 0.12 and p.switch_seed == 0 and not p.switch_per_simulation
    assert afc.HYBRID_AGENT == "afc-ddpg"
    with pytest.raises(ValueError, match="switch_seed"):
        afc.AFCHybridParams(switch_seed=-1)
    rng = np.random.default_rng(7)
    net = afc_net(rng)
    obs = rng.normal(size=(2, 6))
    agents.save_agent(tmp_path / "afc-ddpg", net, {}, obs, mlp_act_batch(net, obs))
    monkeypatch.setattr(agents, "WEIGHTS_DIR", tmp_path)
    reference = afc.make_afc_t()
    for variant in HYBRID_VARIANTS:
        bench = check_hybrid_entry(afc._hybrid_factory, variant, reference, {"horizon": 3.0}, rng)
        assert bench.id == f"afc-{variant}"
        assert bench.system.rule == afc_rule(p, variant)  # held in ticks, A while mu^- < 0.12
    with pytest.raises(ValueError, match="multiple"):
        afc._hybrid_factory("hr0.1")(controller_ts=0.03, dt=0.09, agent_ts=0.09)


def test_afc_hybrids_register_only_with_their_agent():
    ids = {f"afc-{v}" for v in HYBRID_VARIANTS}
    shipped = afc.HYBRID_AGENT in agents.available_agents()
    assert ids & set(list_benchmarks()) == (ids if shipped else set())
