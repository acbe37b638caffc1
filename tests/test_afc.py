"""afc-t: fidelity checks from the AFC reference card, and the system contract."""

from __future__ import annotations

import numpy as np
import pytest

import stlfalsify.systems.afc  # noqa: F401
from stlfalsify.stl import robustness
from stlfalsify.systems import afc as A
from stlfalsify.systems import make

RNG = np.random.default_rng(2021)


def inputs(times, pa, es):
    u = np.empty((len(pa), times.size, 2))
    u[:, :, 0] = np.asarray(pa, dtype=float)[:, None] if np.ndim(pa[0]) == 0 else pa
    u[:, :, 1] = np.asarray(es, dtype=float)[:, None] if np.ndim(es[0]) == 0 else es
    return u


def test_polynomials_and_tables_at_points():
    assert A.throttle_flow_poly(0.0) == pytest.approx(2.821)
    assert A.throttle_flow_poly(10.0) == pytest.approx(2.821 - 0.5231 + 10.299 - 0.63)
    assert A.throttle_flow(30.0, 0.3, 1.0)[0] == pytest.approx(A.throttle_flow_poly(30.0))  # sonic
    assert A.throttle_flow(30.0, 0.9, 1.0)[0] == pytest.approx(
        A.throttle_flow_poly(30.0) * 2 * np.sqrt(0.9 - 0.81)
    )
    assert A.throttle_flow(30.0, 1.0, 1.0)[0] == 0.0
    assert A.throttle_flow(30.0, 1.1, 1.0)[0] < 0.0  # back flow
    w = 1000 * np.pi / 30
    assert A.pumping_poly(w, 0.982) == pytest.approx(
        -0.366 + 0.08979 * w * 0.982 - 0.0337 * w * 0.982**2 + 0.0001 * w**2 * 0.982
    )
    assert A.lookup2(A._WW_N, A._WW_C, A._KAPPA, 1500.0, 0.2) == pytest.approx(0.66)
    assert A.lookup2(A._WW_N, A._WW_C, A._TAU_WW, 1250.0, 0.15) == pytest.approx(
        0.25 * (0.40 + 0.22 + 0.30 + 0.22)
    )
    # N = 900 rpm extrapolates linearly below the first breakpoint
    assert A.lookup2(A._WW_N, A._WW_C, A._KAPPA, 900.0, 0.1) == pytest.approx(0.82)
    assert A.lookup2(A._D_N, A._D_C, A._DELAY, 1000.0, 0.3) == pytest.approx(0.15)


@pytest.mark.parametrize(
    ("pa", "es", "pm", "fuel"),
    [(8.8, 900.0, 0.915, 0.376), (30.0, 1000.0, 0.998, 0.449), (61.1, 1100.0, 0.9998, 0.505)],
)
def test_steady_state_matches_card_and_equilibrium(pa, es, pm, fuel):
    bench = make("afc-t", pedal_max=69.0)
    tr = bench.system.simulate(inputs(bench.system.times, [pa], [es]))
    assert tr["pm"][0, -1] == pytest.approx(pm, abs=1e-3)
    assert tr["fuel"][0, -1] == pytest.approx(fuel, abs=1e-3)
    assert tr["mu"][0, -1] < 1e-9
    # equilibrium: throttle flow = pumping, fuel = air / 14.7
    w = es * np.pi / 30
    net, _ = A._net(pa, w, tr["pm"][0, -1], bench.system._plant)
    assert abs(net) < 1e-9
    assert tr["fuel"][0, -1] == pytest.approx(tr["mc"][0, -1] / 14.7, rel=1e-9)
    assert tr["mode"][0, 0] == 1 and tr["mode"][0, 99] == 1 and tr["mode"][0, 100] == 0


def test_start_up_peak_and_decay():
    # Card (quick Python check, approximate): peaks 0.130 / 0.168 / 0.200 at t ~ 0.32-0.39 s.
    # Converged here (dt = 0.01 sampling): 0.1245 / 0.161 / 0.191, ~5 % lower.
    bench = make("afc-t", dt=0.01)
    tr = bench.system.simulate(inputs(bench.system.times, [8.8, 30.0, 61.1], [900, 1000, 1100]))
    peak = tr["mu"].max(axis=1)
    np.testing.assert_allclose(peak, [0.1245, 0.1614, 0.1914], atol=2e-3)
    t_peak = bench.system.times[tr["mu"].argmax(axis=1)]
    assert np.all((t_peak > 0.3) & (t_peak < 0.42))
    assert np.all(tr["mu"][:, 500:] < 1e-3)


def test_step_halving_changes_mu_by_less_than_1e3():
    res = []
    for sub in (5, 10):
        bench = make("afc-t", substeps=sub)
        t = bench.system.times
        pa = np.where(t >= 15.0 - 1e-9, 61.1, 8.8)[None]
        res.append(bench.system.simulate(inputs(t, pa, [1000.0]))["mu"])
    assert np.abs(res[0] - res[1]).max() < 1e-3
    assert np.isfinite(res[0]).all()


def test_batched_equals_one_by_one():
    bench = make("afc-t")
    t = bench.system.times
    lv = RNG.uniform(size=(4, 5, 2))
    idx = np.minimum((t / 6.0 + 1e-9).astype(int), 4)
    u = np.stack([8.8 + 52.3 * lv[:, idx, 0], 900 + 200 * lv[:, idx, 1]], axis=2)
    full = bench.system.simulate(u)
    for i in range(4):
        one = bench.system.simulate(u[i : i + 1])
        for name in A.OUTPUTS:
            np.testing.assert_array_equal(one[name][0], full[name][i])


def test_specs_parse_and_rq1_s1():
    bench = make("afc-t", pedal_max=69.0)
    for name in bench.spec_texts:
        bench.spec(name)
    t = bench.system.times
    idx = np.minimum((t / 2.0 + 1e-9).astype(int), 14)
    pa = RNG.uniform(8.8, 69.0, (100, 15))[:, idx]
    es = RNG.uniform(900.0, 1100.0, (100, 15))[:, idx]
    tr = bench.system.simulate(inputs(t, pa, es))
    violations = int((tr["mu"] > 0.2).any(axis=1).sum())
    # Paper (RQ1, text only): the traditional controller is not worse than the DRL ones on
    # S1. Here no RQ1 run violates S1: the worst start-up peak is ~0.19 at the input box's
    # corner; steps at t = 2, 4, ... are absorbed by the feed-forward estimator.
    assert violations == 0
    rob = robustness(bench.spec("S1"), tr)
    assert rob.min() > 0
    rob2 = robustness(bench.spec("S1-rq2"), tr)
    assert np.all(np.sign(rob2) == np.sign(rob))


def test_rq2_box_holds_s1_but_the_staliro_demo_pedal_range_does_not():
    # The paper's Breach rows (GNM, CMA-ES: 0/30) search pedal [8.8, 61.1]; its S-TaLiRo rows
    # (SA 9/30, SOAR 11/30) come from an encrypted script. The one readable S-TaLiRo script
    # (the ARCH-2017 demo) searches pedal [0, 61.1]. At 10 ms sampling the start-up peak stays
    # below S1's 0.2 at the Breach box's worst corner, and exceeds it at pedal 0.
    bench = make("afc-t", dt=0.01, pedal_min=0.0)
    t = bench.system.times
    tr = bench.system.simulate(inputs(t, [61.1, 8.8, 0.0], [1100, 1100, 1100]))
    peak = tr["mu"].max(axis=1)
    assert peak[0] < 0.2 and peak[1] < 0.2
    assert peak[2] > 0.2
    rob = robustness(bench.spec("S1"), tr)
    np.testing.assert_allclose(rob, 0.2 - peak, atol=1e-12)
