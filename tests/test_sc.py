"""sc-t: fidelity checks from the SC reference card, and the system contract."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.errors import UnknownNameError
from stlfalsify.stl import robustness
from stlfalsify.systems import make
from stlfalsify.systems import sc as sc_module
from stlfalsify.systems.sc import ARTIFACT_MDL_SETPOINT, N_STATES, SCParams

RNG = np.random.default_rng(2021)


@pytest.fixture(scope="module")
def bench():
    return make("sc-t")


def constant(bench, value, batch=1):
    return np.full((batch, bench.system.times.size, 1), value)


def rq1_inputs(times, n=100, rng=RNG):
    """RQ1's draw: Fs ~ U[3.99, 4.01] sampled at t = 0, 5, ..., 35 and held (8 values)."""
    levels = rng.uniform(3.99, 4.01, (n, 8))
    return levels[:, np.minimum(np.floor(times / 5.0 + 1e-9).astype(int), 7)][:, :, None]


def window(times, a, b):
    return (times >= a - 1e-9) & (times <= b + 1e-9)


# -- plant ----------------------------------------------------------------------------------


def nominal_state():
    p = SCParams()
    x = np.zeros(N_STATES)
    x[[sc_module.X_P, sc_module.X_TW, sc_module.X_FA, sc_module.X_PM]] = p.p0, p.t_w0, p.f_cw, p.p0
    return x, sc_module.plant_array(p), p.pid().as_array()


def test_nominal_point_is_the_cards_equilibrium():
    x, plant, pid = nominal_state()
    q, tc = sc_module._heat_flow(x, plant)
    inv_ua = plant[sc_module._UAA] / x[sc_module.X_FA] ** 0.8 + plant[sc_module._UAB]
    assert q * inv_ua == pytest.approx(25.39, abs=0.01)  # log-mean dT, K
    assert 1 / inv_ua == pytest.approx(356.97, abs=0.01)  # UA, kW/K
    assert q == pytest.approx(9060, rel=2e-3)  # kW
    assert q / 2265.65 == pytest.approx(4.000, abs=1e-4)  # condensed flow = Fs
    assert q / 4.2 == pytest.approx(SCParams().f_cw * 20, rel=1e-9)  # water balance
    dx = np.empty(N_STATES)
    sc_module._rhs(x, 4.0, 90.0, plant, pid, dx)
    np.testing.assert_allclose(dx, 0.0, atol=1e-9)


def test_linearised_closed_loop_eigenvalues():
    x0, plant, pid = nominal_state()
    jac = np.empty((N_STATES, N_STATES))
    dp, dm = np.empty(N_STATES), np.empty(N_STATES)
    for j in range(N_STATES):
        h = 1e-6 * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        sc_module._rhs(xp, 4.0, 90.0, plant, pid, dp)
        sc_module._rhs(xm, 4.0, 90.0, plant, pid, dm)
        jac[:, j] = (dp - dm) / (2 * h)
    eig = np.linalg.eigvals(jac)
    # The card's five (plant + PI integrator); the sixth, -N = -100, is the unused
    # derivative filter of the PID block (TD = 0), decoupled.
    eig = eig[np.abs(eig + 100.0) > 1e-6]
    card = [-3.168, -0.0796 + 1.493j, -0.0796 - 1.493j, -0.3885 + 0.0804j, -0.3885 - 0.0804j]
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(card), atol=6e-4)


@pytest.mark.parametrize(
    "p_ref, flows, offsets",
    [
        (87.0, [3.99, 4.00, 4.01], [3.792, 4.178, 4.565]),
        (85.0, [4.00], [7.133]),
        (90.0, [3.99, 4.01], [-0.369, 0.370]),
    ],
)
def test_steady_state_cooling_flow(p_ref, flows, offsets):
    # The card's steady cooling-flow offsets F_cw + u needed to hold P at p_ref; the PI
    # integrator finds them (the loop decays with a 12.6 s time constant).
    bench = make("sc-t", horizon=300.0, p_ref_final=p_ref)
    u = np.repeat(np.array(flows)[:, None, None], bench.system.times.size, axis=1)
    tr = bench.system.simulate(u)
    np.testing.assert_allclose(tr["Pm"][:, -1], p_ref, atol=1e-6)
    np.testing.assert_allclose(tr["u"][:, -1], offsets, atol=2e-3)


def test_rk4_at_the_grid_step_is_converged():
    u = rq1_inputs(make("sc-t").system.times, n=4)
    for delay in (0.0, 5.0):
        a = make("sc-t", input_delay=delay).system.simulate(u)
        b = make("sc-t", input_delay=delay, substeps=8).system.simulate(u)
        # 5e-5 kPa in the regular loop, 0.04 kPa after the violent zero-steam start.
        assert np.abs(a["Pm"] - b["Pm"]).max() < (1e-4 if delay == 0 else 0.05)


# -- the set-point schedules and RQ2 --------------------------------------------------------


def test_default_setpoint_holds_87(bench):
    tr = bench.system.simulate(constant(bench, 4.0))
    t = bench.system.times
    np.testing.assert_array_equal(tr["P_ref"][0], np.where(t >= 2.0 - 1e-9, 87.0, 90.0))
    max_err = np.abs(tr["error"][0, window(t, 29.9, 35)]).max()
    assert max_err == pytest.approx(0.11, abs=0.005)  # card: within 0.11 kPa of 87


def test_artifact_setpoint_fails_s1_rq2_for_every_input():
    # RQ2 (SC_T.mdl): set-point 85 kPa at 10 s against the band 87 +- 0.5: Pm lies in
    # 84.64 ... 85.28 on [30, 35], so every input falsifies S1-rq2 by >= 1.2 kPa, which is
    # the paper's 30/30 at the first simulation.
    bench = make("sc-t", **ARTIFACT_MDL_SETPOINT)
    tr = bench.system.simulate(constant(bench, 4.0))
    pm = tr["Pm"][0, window(bench.system.times, 30, 35)]
    assert pm.min() == pytest.approx(84.64, abs=0.01)
    assert pm.max() == pytest.approx(85.28, abs=0.01)
    theta = np.vstack([RNG.uniform(3.99, 4.01, (30, 7)), np.full(7, 3.99), np.full(7, 4.01)])
    rho = robustness(
        bench.spec("S1-rq2"), bench.system.simulate(bench.inputs.signals(theta, bench.system.times))
    )
    assert rho.max() < -1.2


def test_default_setpoint_s1_rq2_not_falsified_by_random_inputs(bench):
    # With the paper's intended set-point 87 kPa, SC-T is far from the band edges: the
    # RQ2 result (30/30) does not carry over (see docs/systems.md).
    theta = RNG.uniform(3.99, 4.01, (100, 7))
    tr = bench.system.simulate(bench.inputs.signals(theta, bench.system.times))
    rho = robustness(bench.spec("S1-rq2"), tr)
    assert rho.min() > 0.3
    # S1 (|error| <= 0.5) is the same band as S1-rq2 once P_ref = 87.
    np.testing.assert_allclose(robustness(bench.spec("S1"), tr), rho, atol=1e-9)


# -- RQ1 ----------------------------------------------------------------------------------


def test_rq1_startup_without_steam():
    # The RQ1 models' Rate Transition: Fs = 0 on [0, 5), then the input 5 s late.
    bench = make("sc-t", input_delay=5.0)
    tr = bench.system.simulate(constant(bench, 4.0))
    t = bench.system.times
    np.testing.assert_array_equal(tr["Fs_plant"][0], np.where(t < 5 - 1e-9, 0.0, 4.0))
    assert tr["P"].min() == pytest.approx(43, abs=1)  # card: falls to ~43 kPa
    assert tr["P"].max() == pytest.approx(190, abs=3)  # card: overshoots to ~190 kPa
    # card: max |e| ~ 1.34 on [29.9, 35]; this port gives 1.357 (its solver is RK4, the
    # card's quick check and Simulink's fixed-step "auto" are not recorded).
    assert np.abs(tr["error"][0, window(t, 29.9, 35)]).max() == pytest.approx(1.34, abs=0.03)


def test_rq1_s1_pid_overshoot_comes_from_the_startup():
    # The paper: the traditional PID fails S1 in SC (an instantaneous overshoot). On 100 RQ1
    # random inputs this port fails S1 in every run with the delayed start-up and in no run
    # without it: the violation comes from the zero-steam start, not from the Fs range.
    times = make("sc-t").system.times
    u = rq1_inputs(times)
    delayed, direct = make("sc-t", input_delay=5.0), make("sc-t")
    tr_d, tr_0 = delayed.system.simulate(u), direct.system.simulate(u)
    for name in ("S1", "S1-rq1"):
        assert np.mean(robustness(delayed.spec(name), tr_d) >= 0) == 0.0
        assert np.mean(robustness(direct.spec(name), tr_0) >= 0) == 1.0
    worst = np.abs(tr_d["error"][:, window(times, 29.9, 35)]).max(axis=1)
    assert 1.2 < worst.min() and worst.max() < 1.6


# -- contract -----------------------------------------------------------------------------


def test_limits_along_every_trajectory():
    times = make("sc-t").system.times
    u = rq1_inputs(times, n=20)
    for delay in (0.0, 5.0):
        tr = make("sc-t", input_delay=delay).system.simulate(u)
        assert all(np.isfinite(tr[name]).all() for name in tr)
        assert ((tr["Fs"] >= 3.99) & (tr["Fs"] <= 4.01)).all()
        for name in ("Fcw", "Fa"):
            assert ((tr[name] >= 0.0) & (tr[name] <= 200.0)).all()
    assert tr["Fcw"].min() == 0.0  # the zero-steam start drives the valve shut


def test_batched_equals_one_by_one(bench):
    u = rq1_inputs(bench.system.times, n=5)
    batch = bench.system.simulate(u)
    for i in range(u.shape[0]):
        one = bench.system.simulate(u[i : i + 1])
        for name in bench.system.outputs:
            np.testing.assert_array_equal(batch[name][i], one[name][0])


def test_entry(bench):
    assert bench.inputs.names == tuple(f"Fs_u{j}" for j in range(7))
    np.testing.assert_array_equal(bench.inputs.bounds, np.tile([3.99, 4.01], (7, 1)))
    assert set(bench.spec_texts) == {"S1", "S1-rq2", "S1-rq1", "S2", "S3"}
    assert all(bench.spec(name) is not None for name in bench.spec_texts)
    tr = bench.system.simulate(constant(bench, 4.0))
    np.testing.assert_array_equal(tr["Out4"], tr["Pm"])
    assert robustness(bench.spec("S2"), tr)[0] == pytest.approx(-0.1109, abs=1e-3)
    assert robustness(bench.spec("S3"), tr)[0] > 0


def test_overrides_reach_the_model():
    assert make("sc-t", kp=5.0).params.kp == 5.0
    u = np.full((1, 351, 1), 4.0)
    base = make("sc-t").system.simulate(u)
    other = make("sc-t", kp=5.0).system.simulate(u)
    assert not np.allclose(base["Pm"], other["Pm"])
    with pytest.raises(UnknownNameError):
        make("sc-t", setpoint=85)
    with pytest.raises(ValueError):
        make("sc-t", input_delay=0.05)
