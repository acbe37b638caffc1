"""RQ1 setups and draws per system (cards' §2), the evaluation loop and `stlfalsify evaluate`."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from stlfalsify.cli import main
from stlfalsify.errors import UnknownNameError
from stlfalsify.evaluation import SETUPS, draw, evaluate, setup
from stlfalsify.evaluation.report import radar_scores
from stlfalsify.evaluation.rq1 import SampleHold, UnavailableControllerError, simulate_runs
from stlfalsify.signals import InputSignal, InputSpec
from stlfalsify.systems import Benchmark, black_box, make
from stlfalsify.systems import registry as reg
from stlfalsify.systems.acc import RQ1_SETTINGS

#: The card's RQ1 draw per system: (input, lo, hi, number of levels) in input order.
CARD_RANGES = {
    "acc": [("in_lead", -1.0, 1.0, 15)],
    "afc": [("Pedal_Angle", 8.8, 69.0, 15), ("Engine_Speed", 900.0, 1100.0, 15)],
    "apv": [("xpos", 4.0, 4.0, 1), ("ypos", 12.0, 12.0, 1)],
    "cstr": [("dist", 0.0, 0.5, 7)],
    "lka": [("Vx", 10.0, 30.0, 1), ("e1_initial", -0.5, 0.5, 1), ("e2_initial", -0.1, 0.1, 1)],
    "lr": [("xpos0", -10.0, 10.0, 1)],
    "sc": [("Fs", 3.99, 4.01, 8)],
    "wt": [("vin", 8.0, 16.0, 10)],
    "wtk": [("h_ref", 10.0, 20.0, 4)],
}


def test_every_system_has_a_setup_matching_its_entry():
    assert set(SETUPS) == set(CARD_RANGES)
    for system, s in SETUPS.items():
        bench = make(f"{system}-t", **s.overrides)
        assert s.inputs.input_names == tuple(x.name for x in bench.system.inputs)
        for category, name in s.specs.items():
            assert name is None or bench.spec(name) is not None, (system, category)
        assert s.specs["S1"] == "S1" and s.card


@pytest.mark.parametrize("system", sorted(CARD_RANGES))
def test_draws_are_reproducible_and_within_the_card_ranges(system):
    theta = draw(system, 50, seed=3)
    np.testing.assert_array_equal(theta, draw(system, 50, seed=3))
    expected = CARD_RANGES[system]
    assert theta.shape == (50, sum(k for *_, k in expected))
    lo = np.concatenate([[a] * k for _, a, _, k in expected])
    hi = np.concatenate([[b] * k for _, _, b, k in expected])
    assert (theta >= lo).all() and (theta <= hi).all()
    if system == "apv":  # card §2.3: no randomness, every run is the nominal start
        assert (theta == [4.0, 12.0]).all()
        return
    assert not np.array_equal(theta, draw(system, 50, seed=4))
    if system == "lr":  # card §2: randi([-10, 10])
        assert (theta == np.round(theta)).all() and len(np.unique(theta)) > 10
    else:  # uniform, spread over the range
        assert (theta.min(axis=0) < lo + 0.2 * (hi - lo)).all()
        assert (theta.max(axis=0) > hi - 0.2 * (hi - lo)).all()


def test_draw_arguments():
    with pytest.raises(UnknownNameError, match="acc, afc"):
        draw("nope", 5)
    with pytest.raises(ValueError, match="positive"):
        draw("wtk", 0)


def test_sample_hold_is_the_random_block_behind_a_rate_transition():
    t = np.round(np.arange(301) * 0.1, 10)
    # CSTR: levels at 0, 5, ..., 30 s; the seventh only reaches the last sample.
    u = SampleHold(5.0, 7).values(np.arange(7.0), np.arange(301) * 0.1)[0]
    np.testing.assert_array_equal(u, np.minimum(np.floor(t / 5 + 1e-9), 6))
    assert (u[250:300] == 5).all() and u[300] == 6
    # WT: IC 12 m/s on [0, 60), then level j on [60 (j + 1), 60 (j + 2)), held to 630 s.
    times = np.arange(6301) * 0.1
    v = SampleHold(60.0, 10, delay=60.0, initial=12.0).values(8.0 + np.arange(10), times)[0]
    assert (v[:600] == 12.0).all() and (v[600:1200] == 8.0).all()
    assert v[1199] == 8.0 and v[1200] == 9.0 and v[-1] == 17.0
    assert SampleHold(60.0, 10, delay=60.0).gather_index(times) is None
    np.testing.assert_array_equal(
        SampleHold(8.0, 4).gather_index(times[:241]), [0] * 80 + [1] * 80 + [2] * 80 + [3]
    )


def test_acc_draw_is_the_rq1_entrys_own_parameterisation():
    bench = make("acc-t", **RQ1_SETTINGS)
    theta = draw("acc", 4, seed=1)
    t = bench.system.times
    np.testing.assert_array_equal(
        setup("acc").inputs.signals(theta, t), bench.inputs.signals(theta, t)
    )


def test_identical_rows_are_simulated_once_and_repeated():
    bench = make("wtk-t")
    theta = draw("wtk", 3, seed=0)[[0, 1, 0, 2, 1]]
    tr = simulate_runs(bench, setup("wtk").inputs, theta)
    direct = bench.system.simulate(setup("wtk").inputs.signals(theta, bench.system.times))
    for name in direct.names:
        np.testing.assert_array_equal(tr[name], direct[name])


def test_evaluate_wtk_matches_the_test_suites_finding():
    # tests/test_wtk.py: on RQ1 inputs the PID never satisfies Table 2's S1.
    result = evaluate("wtk", ["t"], n=20, seed=0)
    (c,) = result.controllers
    assert c.id == "wtk-t" and c.summary.n == 20 and c.summary.failed == 0
    assert c.summary.S1 == 0.0 and 0 < c.summary.MAE < c.summary.MAXERR
    assert np.isnan(c.summary.S4) and np.isnan(c.summary.S5)
    assert radar_scores(result)["wtk-t"] == {
        "S1": 0.0,
        "MAE": 0.0,
        "MAXERR": 0.0,
        "S3": c.summary.S3,
    }


def test_unavailable_controller_is_an_error_listing_the_ids():
    # the paper has no SAC agent for WTK, so wtk-sac never ships
    with pytest.raises(UnavailableControllerError, match="wtk-sac.*available for wtk: .*wtk-t"):
        evaluate("wtk", ["t", "sac"], n=2)


# -- CLI --------------------------------------------------------------------------------------


def _nan_bench(**overrides) -> Benchmark:
    """A stand-in controller of wtk whose simulation diverges when h_ref starts above 15."""

    def fn(times, u):
        error = np.abs(u[:, 0] - 15.0) if u[0, 0] <= 15.0 else np.full(times.size, np.nan)
        return {"error": error}

    system = black_box(fn, [InputSignal("h_ref", 0.0, 20.0)], ["error"], 24.0, 0.1)
    texts = {k: v for k, v in make("wtk-t").spec_texts.items() if k in ("S1", "S2", "S3")}
    return Benchmark("wtk-nan", system, InputSpec([(system.inputs[0], SampleHold(8.0, 4))]), texts)


def test_cli_writes_the_three_files(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(reg._REGISTRY, "wtk-nan", _nan_bench)
    argv = ["evaluate", "wtk", "--controllers", "t,nan", "--n", "5", "--seed", "2"]
    assert main([*argv, "--out", str(tmp_path), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "wtk-t: S1 0.000" in captured.out
    failed = int((draw("wtk", 5, 2)[:, 0] > 15).sum())
    assert 0 < failed < 5
    assert f"wtk-nan: {failed} of 5 simulations failed" in captured.err
    rows = list(csv.DictReader((tmp_path / "rq1_wtk.csv").open()))
    assert [r["controller"] for r in rows] == ["wtk-t", "wtk-nan"]
    assert rows[1]["failed"] == str(failed) and float(rows[1]["S1"]) <= 1 - failed / 5
    assert rows[0]["S4"] == "" and rows[0]["S5"] == ""
    md = (tmp_path / "rq1_wtk.md").read_text()
    assert "| `wtk-t` | 5 | 0 | 0 |" in md and "S1 = `S1`" in md
    assert (tmp_path / "rq1_wtk.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_errors(tmp_path, capsys):
    out = ["--out", str(tmp_path), "--quiet"]
    assert main(["evaluate", "wtk", "--controllers", "sac", *out]) == 2
    err = capsys.readouterr().err
    assert "no benchmark wtk-sac" in err and "available for wtk: " in err and "wtk-t" in err
    assert main(["evaluate", "demo", *out]) == 2
    assert "unknown RQ1 system 'demo'" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="--n"):
        main(["evaluate", "wtk", "--n", "0", *out])
    assert not list(tmp_path.iterdir())


def test_acc_drl_controllers_are_built_without_early_termination(monkeypatch):
    """ACC's RQ1 model ANDs the RL models' isdone with 0: its DRL entries get
    terminate=False on top of RQ1_SETTINGS, the MPC entry does not."""
    from stlfalsify.evaluation import rq1

    calls = {}

    def recording_make(bench_id, **overrides):
        calls[bench_id] = overrides
        raise RuntimeError("recorded")

    monkeypatch.setattr(rq1, "make", recording_make)
    monkeypatch.setattr(rq1, "controller_ids", lambda system, cs: [f"{system}-{c}" for c in cs])
    for controller in ("t", "ddpg", "sac"):
        with pytest.raises(RuntimeError, match="recorded"):
            rq1.evaluate("acc", [controller], n=1)
    assert "terminate" not in calls["acc-t"]
    assert calls["acc-ddpg"]["terminate"] is False and calls["acc-sac"]["terminate"] is False
    assert calls["acc-ddpg"]["horizon"] == calls["acc-t"]["horizon"]  # RQ1_SETTINGS for both
