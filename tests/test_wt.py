"""wt-t: validation against the artifact's reference run, limits, batching and the specs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import stlfalsify.systems.wt  # noqa: F401  (registers wt-t)
from stlfalsify.errors import UnknownNameError
from stlfalsify.stl import robustness
from stlfalsify.systems import make
from stlfalsify.systems import wt as wt_module
from stlfalsify.systems.wt import DRL_PITCH_CAP, WTParams

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "reference" / "data"
WIND_FILE = DATA / "wt_wind_ClassA_12_19_1.csv"
REF_FILE = DATA / "wt_reference_run_1s.csv"

STEP_8_16 = [8.0] + [16.0] * 8  # a gust 8 -> 16 m/s at 70 s


@pytest.fixture(scope="module")
def bench():
    return make("wt-t")


def simulate(bench, levels):
    s = bench.system
    return s.simulate(bench.inputs.signals(np.atleast_2d(levels), s.times))


# -- parameters ------------------------------------------------------------------------------


def test_derived_parameters_match_the_card():
    p = WTParams()
    assert p.inertia == pytest.approx(35_444_067.06, abs=0.01)
    assert p.tower_mass == pytest.approx(480_654.25)
    assert p.tower_damper == pytest.approx(19_324.63, abs=0.01)
    assert p.tower_stiffness == pytest.approx(1_942_359.46, abs=0.01)
    assert p.x_t0 == pytest.approx(0.362939, abs=1e-6)
    assert p.ki / p.kp == pytest.approx(1 / 2.333333, rel=1e-6)
    c = wt_module._param_array(p)
    assert c[wt_module._MA] == pytest.approx(481_146.8, abs=0.1)
    assert c[wt_module._FA] == pytest.approx(7637.25, abs=0.01)
    # the card's map character: cP(7.55, 0) = 0.584, peak 0.647 near lambda 9.61 at theta 0
    cp = wt_module.CP_COEFFS
    assert wt_module._aero(7.55, 0.0, cp) == pytest.approx(0.584, abs=1e-3)
    lam = np.linspace(3, 12, 9001)
    vals = np.array([wt_module._aero(x, 0.0, cp) for x in lam])
    assert vals.max() == pytest.approx(0.647, abs=1e-3)
    assert lam[vals.argmax()] == pytest.approx(9.61, abs=0.01)


def test_torque_law_regions_are_continuous():
    c = wt_module._param_array(WTParams())
    law = wt_module._torque_law
    for speed, lo_region, hi_region in ((91.21091, 1.5, 2.0), (119.01377, 2.0, 2.5)):
        lo, r_lo = law(speed - 1e-6, 0.0, c)
        hi, r_hi = law(speed + 1e-6, 0.0, c)
        assert (r_lo, r_hi) == (lo_region, hi_region)
        assert lo == pytest.approx(hi, rel=2e-4)
    assert law(121.6805 - 1e-6, 0.0, c)[0] == pytest.approx(law(121.6805, 0.0, c)[0], rel=2e-4)
    assert law(100.0, 0.02, c) == (pytest.approx(52966.1), 3.0)  # pitched: region 3
    assert law(60.0, 0.0, c) == (0.0, 1.0)


# -- validation against the reference run ----------------------------------------------------


@pytest.fixture(scope="module")
def reference_run():
    if not (WIND_FILE.is_file() and REF_FILE.is_file()):
        pytest.skip(f"reference data absent (expected {WIND_FILE} and {REF_FILE})")
    wind = np.loadtxt(WIND_FILE, delimiter=",", skiprows=1)
    ref = np.loadtxt(REF_FILE, delimiter=",", skiprows=1)
    system = make("wt-t", dt=0.01).system  # the reference run's step
    return system, system.simulate_wind(wind[:, 0], wind[:, 1]), ref


def test_reference_run_statistics(reference_run):
    system, tr, ref = reference_run
    after = system.times > 30 + 1e-9  # the reference's samples t in (30, 630]
    omega, theta, mg = (np.asarray(tr[k])[0][after] for k in ("Omega", "theta", "Mg"))
    card = {  # reference card section 9 (the run at dt = 0.01, 60 000 samples)
        "Omega mean": (omega.mean(), 12.075),
        "Omega std": (omega.std(), 0.2215),
        "Omega max": (omega.max(), 12.747),
        "theta mean": (theta.mean(), 4.7979),
        "theta max": (theta.max(), 11.026),
        "Mg mean": (mg.mean(), 42_565.0),
        "Mg min": (mg.min(), 32_769.0),
        "xT mean": (np.asarray(tr["xT"])[0][after].mean(), 0.786),
    }
    for name, (got, want) in card.items():
        assert got == pytest.approx(want, rel=5e-3), name
    # and against the 1-s samples of the reference file
    idx = np.round(ref[:, 0] / system.dt).astype(int)
    for j, name in enumerate(("Omega", "theta", "Mg", "xT"), start=1):
        got = np.asarray(tr[name])[0][idx]
        assert got.mean() == pytest.approx(ref[:, j].mean(), rel=5e-3), name
        assert got.max() == pytest.approx(ref[:, j].max(), rel=5e-3), name


def test_reference_run_trace(reference_run):
    system, tr, ref = reference_run
    idx = np.round(ref[:, 0] / system.dt).astype(int)
    # documented tolerances (docs/systems_wt.md): max |error| over the 600 samples
    tolerance = {"Omega": 0.01, "theta": 0.05, "Mg": 300.0, "xT": 0.01}  # rpm, deg, N m, m
    for j, name in enumerate(("Omega", "theta", "Mg", "xT"), start=1):
        err = np.abs(np.asarray(tr[name])[0][idx] - ref[:, j])
        assert err.max() <= tolerance[name], (name, err.max())
    k100 = round(100 / system.dt)
    assert tr["theta"][0][k100] == pytest.approx(5.851, abs=0.01)
    assert tr["Omega"][0][k100] == pytest.approx(12.1097, abs=0.005)
    assert tr["Mg"][0][k100] == pytest.approx(43_515, abs=20)


# -- contract: batching, limits, aliases ------------------------------------------------------


def test_batched_equals_one_by_one(bench):
    s = bench.system
    theta = np.random.default_rng(5).uniform(8, 16, (3, 9))
    u = bench.inputs.signals(theta, s.times)
    batched = s.simulate(u)
    for b in range(3):
        single = s.simulate(u[b : b + 1])
        for name in s.outputs:
            np.testing.assert_array_equal(batched[name][b], single[name][0], err_msg=name)


def test_limits_are_respected(bench):
    s = bench.system
    theta = np.vstack([STEP_8_16, [16, 8] * 4 + [16], np.random.default_rng(7).uniform(8, 16, 9)])
    tr = simulate(bench, theta)
    dt = s.dt
    theta_d, mg = np.asarray(tr["theta_d"]), np.asarray(tr["Mg"])
    assert np.all(np.abs(np.diff(theta_d, axis=1)) <= 8.0 * dt * (1 + 1e-9))  # deg per step
    assert np.all(np.abs(np.diff(mg, axis=1)) <= 15000.0 * dt * (1 + 1e-9))  # N m per step
    assert mg.max() <= 47402.91 and theta_d.min() >= 0.0
    assert np.all(mg[:, 0] == 0.0) and np.all(theta_d[:, 0] == 0.0)  # rate limiters' IC
    assert np.all(np.isin(np.asarray(tr["region"]), [1.0, 1.5, 2.0, 2.5, 3.0]))
    for alias, name in wt_module._ALIASES.items():
        np.testing.assert_array_equal(tr[alias], tr[name])


# -- specifications -------------------------------------------------------------------------


def test_s1_gust_falsifies_constant_wind_does_not(bench):
    tr = simulate(bench, np.vstack([[16.0] * 9, STEP_8_16, [12.0] * 9]))
    rho = robustness(bench.spec("S1"), tr)
    np.testing.assert_allclose(robustness(bench.spec("S1-rq2"), tr), rho)
    np.testing.assert_allclose(robustness(bench.spec("WT1"), tr), rho)
    assert rho[0] == pytest.approx(14.2 - 12.177, abs=0.01)  # card: 16 m/s gives 12.17 deg
    assert -0.6 < rho[1] < 0  # card (ZOH wind): the 8 -> 16 gust peaks at 14.67 deg
    assert rho[2] > 9
    for name in ("S2", "S3", "S4", "WT2", "WT3", "WT4"):
        assert np.all(np.isfinite(robustness(bench.spec(name), tr))), name


def test_drl_pitch_cap_makes_s1_unfalsifiable():
    capped = make("wt-t", pitch_cap=DRL_PITCH_CAP)
    tr = simulate(capped, STEP_8_16)
    assert tr["theta_d"].max() <= math.degrees(DRL_PITCH_CAP) + 1e-9
    assert robustness(capped.spec("S1"), tr) > 0.4
    with pytest.raises(ValueError, match="agent"):  # the agent runs in wt-ddpg / wt-ppo
        make("wt-t", torque_controller="agent")
    with pytest.raises(UnknownNameError):
        make("wt-t", no_such_parameter=1.0)


def test_entry(bench):
    assert bench.inputs.dim == 9 and bench.system.times.size == 6301
    assert bench.inputs.bounds.tolist() == [[8.0, 16.0]] * 9
    assert set(bench.specs) >= {"S1", "S1-rq2", "S2", "S3", "S4", "WT1", "WT2", "WT3", "WT4"}
