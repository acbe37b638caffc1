"""The RQ1 metrics on small hand-made traces whose answers are worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from stlfalsify.evaluation.metrics import (
    PatternError,
    evaluate_runs,
    moments,
    recovery_counts,
    satisfied,
    steady_fraction,
    summarise,
    violation_errors,
)
from stlfalsify.stl import parse, robustness
from stlfalsify.stl.ast import Interval
from stlfalsify.trace import Trace

T5 = np.arange(5.0)  # t = 0, 1, 2, 3, 4 s
T6 = np.arange(6.0)


def trace(times, **rows):
    return Trace(times, {k: np.atleast_2d(np.asarray(v, dtype=float)) for k, v in rows.items()})


def test_moments_are_the_grid_samples_in_the_closed_window():
    t = np.arange(11) * 0.1  # 0.30000000000000004 etc.: the tolerance keeps both ends
    np.testing.assert_array_equal(np.flatnonzero(moments(t, Interval(0.3, 0.5))), [3, 4, 5])
    np.testing.assert_array_equal(np.flatnonzero(moments(t, Interval(0.0, 50.0))), range(11))


def test_s1_s5_satisfaction_is_robustness_at_least_zero():
    tr = trace(T5, x=[[0.1, 0.2, 0.5, 0.3, 0.0], [0.1, 0.6, 0.3, 0.2, 0.1]])
    np.testing.assert_array_equal(satisfied(parse("alw_[0,4] (x[t] <= 0.5)"), tr), [True, False])
    # eventually: run 0 reaches 0.5 at t = 2 (robustness 0 counts as satisfied)
    np.testing.assert_array_equal(satisfied(parse("ev_[0,4] (x[t] >= 0.5)"), tr), [True, True])
    np.testing.assert_array_equal(satisfied(parse("ev_[0,4] (x[t] >= 0.55)"), tr), [False, True])


def test_s2_errors_over_the_violating_moments_only():
    # alw_[1,3] (e == 0): moments t = 1, 2, 3 with |e| = 0.2, 0, 0.4. T = {1, 3}:
    # average 0.3 (not 0.2, the mean over the whole window), maximum 0.4; the samples at
    # t = 0 and 4 lie outside I. A run that never violates has errors 0.
    tr = trace(T5, e=[[9.0, 0.2, 0.0, -0.4, 9.0], [0.5, 0.0, 0.0, 0.0, 0.5]])
    mae, maxerr = violation_errors(parse("alw_[1,3] (e[t] == 0)"), tr)
    np.testing.assert_allclose(mae, [0.3, 0.0])
    np.testing.assert_allclose(maxerr, [0.4, 0.0])


def test_s2_error_of_a_one_sided_bound_and_of_a_conjunction():
    # ACC-like v <= 1: violations 0.5 (t = 1) and 1.0 (t = 2); MAE 0.75, MAXERR 1.
    tr = trace(T5, v=[0.5, 1.5, 2.0, 1.0, 0.9])
    mae, maxerr = violation_errors(parse("alw_[0,4] (v[t] <= 1)"), tr)
    assert (mae[0], maxerr[0]) == pytest.approx((0.75, 1.0))
    # LKA-like |a| == 0 and |b| == 0: the depth is max(|a|, |b|) = 0.2, 0.1, 0.3.
    tr = trace(T5[:3], a=[0.0, 0.1, -0.3], b=[0.2, 0.0, 0.1])
    mae, maxerr = violation_errors(parse("alw_[0,2] (abs(a[t]) == 0 and abs(b[t]) == 0)"), tr)
    assert (mae[0], maxerr[0]) == pytest.approx((0.2, 0.3))


def test_s2_union_of_windows():
    # WTK-like: windows [0, 1] and [3, 4]; |e| = 0.1, 0, | 0.5 |, 0.2, 0.4 -> T = {0, 3, 4}.
    tr = trace(T5, e=[0.1, 0.0, 0.5, 0.2, 0.4])
    spec = parse("alw_[0,1] (e[t] == 0) and alw_[3,4] (e[t] == 0)")
    mae, maxerr = violation_errors(spec, tr)
    assert (mae[0], maxerr[0]) == pytest.approx((0.7 / 3, 0.4))


def test_s3_fraction_of_moments_from_which_phi3_holds_for_the_inner_window():
    # ev_[0,3] alw_[0,1] (e <= 0.15) with e = 0.3, 0.1, 0.1, 0.2, 0.1, 0.1: steady at t = 1
    # only (t = 0: 0.3; t = 2: e(3) = 0.2; t = 3: 0.2): 1 of 4 moments.
    e = [0.3, 0.1, 0.1, 0.2, 0.1, 0.1]
    tr = trace(T6, e=[e, [0.3] * 6])
    spec = parse("ev_[0,3] alw_[0,1] (e[t] <= 0.15)")
    np.testing.assert_allclose(steady_fraction(spec, tr), [0.25, 0.0])
    # positive iff S3 holds
    np.testing.assert_array_equal(steady_fraction(spec, tr) > 0, robustness(spec, tr) >= 0)
    # the inner window is truncated at the trace end: over I = [0, 5] also t = 4 and 5
    spec = parse("ev_[0,5] alw_[0,1] (e[t] <= 0.15)")
    assert steady_fraction(spec, tr)[0] == pytest.approx(3 / 6)


def test_s3_union_of_windows():
    # WTK-like disjunction: moments t = 0, 1 and 4, 5; steady (e <= 0.15 now and 1 s later)
    # at t = 1, 4, 5 -> 3 of 4.
    tr = trace(T6, e=[0.3, 0.1, 0.1, 0.9, 0.1, 0.1])
    spec = parse("ev_[0,1] alw_[0,1] (e[t] <= 0.15) or ev_[4,5] alw_[0,1] (e[t] <= 0.15)")
    assert steady_fraction(spec, tr)[0] == pytest.approx(0.75)


def test_s4_counts_fluctuating_moments_and_their_recoveries():
    # alw_[0,5] (not (e <= 0.5) -> ev_[0,1] (e <= 0.5)), e = 0.2, 0.7, 0.6, 0.3, 0.9, 0.8.
    # Fluctuating (e > 0.5): t = 1, 2, 4, 5 -> n_v = 4. Recovers within 1 s: t = 2 (e(3) =
    # 0.3) only; t = 1 sees 0.7, 0.6; t = 4 sees 0.9, 0.8; t = 5 its truncated window 0.8.
    spec = parse("phi3 := e[t] <= 0.5; alw_[0,5] (not phi3 => ev_[0,1] phi3)")
    tr = trace(T6, e=[[0.2, 0.7, 0.6, 0.3, 0.9, 0.8], [0.1] * 6, [0.2, 0.7, 0.3, 0.2, 0.1, 0.1]])
    n_r, n_v = recovery_counts(spec, tr)
    np.testing.assert_array_equal(n_v, [4, 0, 1])
    np.testing.assert_array_equal(n_r, [1, 0, 1])
    runs = evaluate_runs(tr, {"S4": spec})
    np.testing.assert_allclose(runs.s4, [0.25, 1.0, 1.0])  # n_v = 0: vacuously 1
    summary = summarise(runs)
    assert summary.S4 == pytest.approx(2.25 / 3) and summary.s4_defined == 2
    # S4 holds iff n_r == n_v
    np.testing.assert_array_equal(robustness(spec, tr) >= 0, n_r == n_v)


def test_s4_strict_premise_is_active_only_above_the_bound():
    # WT-like theta > 14: at theta = 14 exactly the premise is not active.
    tr = trace(T5, theta=[14.0, 15.0, 13.0, 14.0, 14.5])
    n_r, n_v = recovery_counts(parse("alw_[0,4] (theta[t] > 14 -> ev_[0,1] (theta[t] <= 14))"), tr)
    assert (n_r[0], n_v[0]) == (1, 2)  # t = 1 recovers at t = 2; t = 4 has no time left


def test_evaluate_runs_and_summary_with_a_failed_run():
    specs = {
        "S1": parse("alw_[0,4] (abs(e[t]) <= 0.5)"),
        "S2": parse("alw_[0,4] (e[t] == 0)"),
        "S3": parse("ev_[0,4] alw_[0,1] (abs(e[t]) <= 0.15)"),
        "S4": None,
        "S5": parse("ev_[0,4] (abs(v[t]) >= 1)"),
    }
    e = [[0.0, 0.2, 0.1, 0.1, 0.1], [0.0, 0.6, 0.0, 0.0, 0.0], [0.0, np.nan, 0.0, 0.0, 0.0]]
    v = [[0.0, 2.0, 0.0, 0.0, 0.0]] * 3
    runs = evaluate_runs(trace(T5, e=e, v=v), specs)
    np.testing.assert_array_equal(runs.failed, [False, False, True])
    np.testing.assert_array_equal(runs.s1, [1.0, 0.0, 0.0])  # a NaN trace is no pass
    np.testing.assert_array_equal(runs.s5, [1.0, 1.0, 0.0])
    np.testing.assert_allclose(runs.mae, [0.125, 0.6, np.nan])
    np.testing.assert_allclose(runs.maxerr, [0.2, 0.6, np.nan])
    # steady (|e| <= 0.15 on [t, t + 1]): t = 2, 3, 4 in both runs (t = 0 and 1 see 0.2 / 0.6)
    np.testing.assert_allclose(runs.s3, [0.6, 0.6, np.nan])
    assert np.isnan(runs.s4).all()
    s = summarise(runs)
    assert (s.n, s.failed) == (3, 1)
    assert s.S1 == pytest.approx(1 / 3) and s.S5 == pytest.approx(2 / 3)
    assert s.MAE == pytest.approx((0.125 + 0.6) / 2) and s.MAXERR == pytest.approx(0.4)
    assert s.S3 == pytest.approx(0.6) and np.isnan(s.S4) and s.s4_defined == 0


def test_specs_outside_their_pattern_are_refused():
    tr = trace(T5, e=np.zeros(5))
    with pytest.raises(PatternError, match="S2"):
        violation_errors(parse("ev_[0,1] (e[t] == 0)"), tr)
    with pytest.raises(PatternError, match="S3"):
        steady_fraction(parse("alw_[0,1] (e[t] <= 0)"), tr)
    with pytest.raises(PatternError, match="S4"):
        recovery_counts(parse("alw_[0,1] (e[t] <= 0)"), tr)
    with pytest.raises(PatternError, match="no sample"):
        violation_errors(parse("alw_[7,8] (e[t] == 0)"), tr)
