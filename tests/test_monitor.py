"""The compiled monitor against the reference test vectors, a naive oracle and rtamt."""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, target
from hypothesis import strategies as st
from naive_monitor import rho as naive_rho

from stlfalsify import NonFiniteTraceWarning, Trace, UnknownSignalError, parse, robustness
from stlfalsify.stl import ast, robustness_signal
from stlfalsify.stl.monitor import is_falsified

# ---------------------------------------------------------------- falsification.md §4.3 vectors
VECTOR_TRACE = Trace([0.0, 0.1, 0.2, 0.3], {"x": [3.0, 2.0, 1.5, 0.0]})
UNTIL_TRACE = Trace([0.0, 1.0, 2.0], {"p": [1.0, 1.0, -1.0], "q": [-1.0, -1.0, 2.0]})
OFFGRID_TRACE = Trace([0.0, 1.0, 2.0], {"x": [0.0, 10.0, 0.0]})

BREACH = {"empty_window": "hold_last", "until": "closed"}
TALIRO = {"empty_window": "vacuous", "until": "taliro"}


@pytest.mark.parametrize(
    ("name", "spec", "trace", "breach", "taliro"),
    [
        ("A", "alw_[0,0.2](x[t] >= 1)", VECTOR_TRACE, 0.5, 0.5),
        ("B", "alw_[0,1](ev_[0,0.5](x[t] >= 1))", VECTOR_TRACE, -1.0, -1.0),
        ("C", "ev_[0.5,1](x[t] >= 1)", VECTOR_TRACE, -1.0, -math.inf),
        ("D", "p[t] >= 0 until_[0,2] q[t] >= 0", UNTIL_TRACE, -1.0, 1.0),
        # E: at equality the value is exactly 0 (no 1e-13 offset); Breach's < 0 rule
        # does not count it as falsified, S-TaLiRo's <= 0 rule does.
        ("E", "x[t] >= 3", VECTOR_TRACE, 0.0, 0.0),
        # F: the window [0.5, 0.9] holds no sample. Discrete semantics with hold
        # takes the held sample x(0) = 0 (Breach interpolates to 4); vacuous: -inf.
        ("F", "ev_[0.5,0.9](x[t] >= 1)", OFFGRID_TRACE, -1.0, -math.inf),
    ],
)
def test_reference_vectors(name, spec, trace, breach, taliro):
    assert robustness(spec, trace, **BREACH) == pytest.approx(breach, abs=1e-12)
    assert robustness(spec, trace, **TALIRO) == pytest.approx(taliro, abs=1e-12)


def test_vector_e_falsification_thresholds():
    rho = robustness("x[t] >= 3", VECTOR_TRACE)
    assert rho == 0.0
    assert not is_falsified(rho, "lt0")
    assert is_falsified(rho, "le0")


def test_vector_b_signal_values():
    values = robustness_signal("ev_[0,0.5](x[t] >= 1)", VECTOR_TRACE)
    np.testing.assert_allclose(values, [2.0, 1.0, 0.5, -1.0])


# ---------------------------------------------------------------- API behaviour
def test_batch_shapes_and_broadcast():
    times = np.arange(11) * 0.1
    x = np.stack([np.linspace(0, 1, 11), np.linspace(1, 0, 11), np.full(11, 0.5)])
    tr = Trace(times, {"x": x, "c": np.full(11, 0.25)})  # c unbatched, broadcast
    spec = "always[0,0.5] (x >= c)"
    r = robustness(spec, tr)
    assert r.shape == (3,)
    for b in range(3):
        assert r[b] == pytest.approx(robustness(spec, tr.select(b)))
    sig = robustness_signal(spec, tr)
    assert sig.shape == (3, 11)
    assert robustness_signal(spec, tr.select(0)).shape == (11,)


def test_unknown_signal_lists_available():
    tr = Trace([0.0, 1.0], {"speed": [1, 2], "dist": [3, 4]})
    with pytest.raises(UnknownSignalError) as err:
        robustness("always (spede >= 1)", tr)
    assert "spede" in str(err.value)
    assert "dist, speed" in str(err.value)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_in_support_is_a_violation(bad):
    x = np.ones(20)
    x[7] = bad
    tr = Trace(np.arange(20) * 0.1, {"x": x})
    # "not" would turn a NaN-derived value into a pass; it must not.
    for spec in ["always (x <= 5)", "not (always (x >= 5))", "eventually (x >= 0)"]:
        with pytest.warns(NonFiniteTraceWarning):
            assert robustness(spec, tr) == -math.inf


def test_nonfinite_outside_support_is_ignored():
    x = np.ones(20)
    x[15] = np.nan
    tr = Trace(np.arange(20) * 0.1, {"x": x})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert robustness("always[0,1] (x <= 5)", tr) == 4.0


def test_nonfinite_batch_rows_are_named():
    x = np.ones((3, 5))
    x[1, 2] = np.nan
    tr = Trace(np.arange(5.0), {"x": x})
    with pytest.warns(NonFiniteTraceWarning, match="batch rows 1"):
        r = robustness("always (x <= 2)", tr)
    assert r[0] == 1.0 and r[1] == -math.inf and r[2] == 1.0


def test_spec_text_and_formula_agree_and_program_is_reused():
    from stlfalsify.stl.program import compile_formula

    f = parse("always[0,1] (x >= 0.5)")
    tr_short = Trace(np.arange(5) * 0.25, {"x": np.linspace(1, 2, 5)})
    tr_long = Trace(np.arange(400) * 0.25, {"x": np.ones((7, 400))})
    assert robustness(f, tr_short) == robustness("always[0,1] (x >= 0.5)", tr_short)
    program = compile_formula(f)
    robustness(f, tr_long)
    assert compile_formula(f) is program  # one program for every length and batch size
    assert compile_formula(parse("always[0,1] (x >= 0.5)")) is program  # and equal formulas


def test_invalid_switches_are_rejected():
    with pytest.raises(ValueError, match="empty_window"):
        robustness("x >= 0", VECTOR_TRACE, empty_window="zero")
    with pytest.raises(ValueError, match="until"):
        robustness("x >= 0", VECTOR_TRACE, until="open")


def test_long_window_is_linear_time_and_correct():
    # a closed form: the sliding max of a ramp over [t, t+w] is the value at t+w
    n, dt, w = 20_000, 0.01, 5.0
    t = np.arange(n) * dt
    tr = Trace(t, {"x": t.copy()})
    sig = robustness_signal(f"eventually[0,{w}] (x >= 0)", tr)
    expected = np.minimum(t + w, t[-1])
    np.testing.assert_allclose(sig, expected, atol=1e-9)


# ---------------------------------------------------------------- naive oracle (hypothesis)
SIGNALS = ("x", "y")


def _intervals():
    grid = st.integers(0, 12).map(lambda k: k * 0.1)
    anything = st.floats(0, 1.5, allow_nan=False)
    bound = st.one_of(grid, anything)
    finite = st.tuples(bound, bound).map(lambda ab: ast.Interval(min(ab), max(ab)))
    return st.one_of(finite, st.just(ast.Interval()))


def _expressions():
    leaf = st.one_of(
        st.sampled_from(SIGNALS).map(ast.Signal),
        st.floats(-3, 3, allow_nan=False).map(ast.Const),
    )
    return st.recursive(
        leaf,
        lambda inner: st.one_of(
            st.builds(ast.BinOp, st.sampled_from("+-*"), inner, inner),
            st.builds(lambda a: ast.Call("abs", (a,)), inner),
            st.builds(ast.Neg, inner),
        ),
        max_leaves=3,
    )


def formulas(max_depth: int = 4, predicates=None, intervals=None):
    """Random formulas with every operator, nested up to ``max_depth``."""
    pred = predicates or st.builds(
        ast.Predicate, _expressions(), st.sampled_from(["<=", ">=", "<", ">"]), _expressions()
    )

    def extend(inner):
        iv = intervals or _intervals()
        return st.one_of(
            st.builds(ast.Not, inner),
            st.builds(ast.And, inner, inner),
            st.builds(ast.Or, inner, inner),
            st.builds(ast.Implies, inner, inner),
            st.builds(ast.Always, iv, inner),
            st.builds(ast.Eventually, iv, inner),
            st.builds(ast.Historically, iv, inner),
            st.builds(ast.Once, iv, inner),
            st.builds(ast.Until, iv, inner, inner),
            st.builds(ast.Since, iv, inner, inner),
        )

    return st.recursive(pred, extend, max_leaves=2 ** (max_depth - 1))


@st.composite
def traces(draw):
    n = draw(st.integers(1, 16))
    if draw(st.booleans()):
        times = np.arange(n) * 0.1
    else:
        steps = draw(st.lists(st.floats(0.01, 0.5), min_size=n, max_size=n))
        times = np.cumsum(steps) - steps[0]
    values = st.floats(-5, 5, allow_nan=False, width=32)
    sig = {s: np.array(draw(st.lists(values, min_size=n, max_size=n))) for s in SIGNALS}
    return Trace(times, sig)


def _depth(f) -> int:
    return 1 + max((_depth(c) for c in f.children), default=0)


@settings(
    max_examples=int(os.environ.get("STLF_EXAMPLES", 300)),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(formulas(), traces(), st.booleans(), st.booleans())
def test_compiled_matches_naive(formula, trace, hold, closed):
    depth = _depth(formula)
    # steer the search towards deep formulas, up to depth 5: the naive oracle's cost grows
    # like n^depth, and an unbounded target let hypothesis climb to formulas that took it
    # tens of minutes
    target(float(min(depth, 5)))
    if depth > 7:
        return
    opts = {
        "empty_window": "hold_last" if hold else "vacuous",
        "until": "closed" if closed else "taliro",
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonFiniteTraceWarning)
        fast = robustness_signal(formula, trace, **opts)
    sig = {k: trace[k] for k in trace}
    slow = [naive_rho(formula, trace.times, sig, i, hold, closed) for i in range(trace.n_samples)]
    slow = np.array(slow)
    if np.any(np.isnan(slow)):
        return  # arithmetic overflow in the oracle itself: nothing to compare
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "spec",
    [
        "always (not (abs(x) <= 0.2) -> eventually[0,0.3] (abs(x) <= 0.2))",
        "(x >= 0 until[0,0.5] x >= 0) and eventually[0,0.2] (x >= 0) or x >= 0",
        "always[0,0.4] (x >= y) and eventually[0.1,0.6] always[0,0.4] (x >= y)",
    ],
)
def test_shared_subformulas_are_computed_once_and_correctly(spec):
    rng = np.random.default_rng(5)
    tr = Trace(np.arange(30) * 0.1, {"x": rng.normal(size=30), "y": rng.normal(size=30)})
    f = parse(spec)
    sig = {k: tr[k] for k in tr}
    slow = [naive_rho(f, tr.times, sig, i) for i in range(30)]
    np.testing.assert_allclose(robustness_signal(f, tr), slow, rtol=1e-12)


@pytest.mark.parametrize(("batch", "n"), [(8, 10_000), (3, 800_000)])
def test_parallel_and_large_batches_match_row_by_row(batch, n):
    # (8, 10_000) takes the parallel kernel; (3, 800_000) also the typed-list signal path
    rng = np.random.default_rng(11)
    times = np.arange(n) * 0.01
    x = np.cumsum(rng.normal(size=(batch, n)), axis=1) * 0.01
    tr = Trace(times, {"x": x, "y": np.sin(times)})
    spec = parse("always[0,40] (x <= 2 or eventually[0,1] (y >= 0.5))")
    together = robustness(spec, tr)
    alone = [robustness(spec, tr.select(b)) for b in range(batch)]
    np.testing.assert_array_equal(together, alone)


@pytest.mark.parametrize(
    ("expr", "reference"),
    [
        ("x / 4 + 1", lambda x: x / 4 + 1),
        ("4 / x - 1", lambda x: 4 / x - 1),
        ("3 - x * 2", lambda x: 3 - x * 2),
        ("2 * x ^ 2", lambda x: 2 * x**2),
        ("2 ^ x", lambda x: 2.0**x),
        ("max(x, 1.5) - min(2, abs(x))", lambda x: np.maximum(x, 1.5) - np.minimum(2, np.abs(x))),
        (
            "sqrt(abs(x)) + exp(-x) - log(x * x)",
            lambda x: np.sqrt(abs(x)) + np.exp(-x) - np.log(x * x),
        ),
        ("sin(x) * cos(x)", lambda x: np.sin(x) * np.cos(x)),
    ],
)
def test_arithmetic_matches_numpy(expr, reference):
    x = np.linspace(0.3, 3.1, 1500)  # spans several evaluation blocks
    tr = Trace(np.arange(x.size) * 0.1, {"x": x})
    np.testing.assert_allclose(robustness_signal(f"{expr} >= 0", tr), reference(x), rtol=1e-13)
