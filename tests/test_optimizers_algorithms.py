"""Fidelity tests of each optimiser's algorithm against the reference (Breach / S-TaLiRo)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.stats import norm, qmc

from stlfalsify.optimizers import kriging, make_optimizer
from stlfalsify.optimizers.base import Optimizer
from stlfalsify.optimizers.halton import first_primes, halton_points
from stlfalsify.optimizers.nelder_mead import nelder_mead
from stlfalsify.optimizers.soar import _crowding_distance, _finite, _pareto


def ask_all(opt: Optimizer, f, budget: int) -> NDArray[np.float64]:
    """Every point asked (repeats included) until the optimiser stops or ``budget`` points."""
    asked: list[NDArray[np.float64]] = []
    while not opt.stopped and len(asked) < budget:
        x = opt.ask(budget - len(asked))
        asked.extend(x)
        opt.tell(x, np.array([f(xi) for xi in x]))
    return np.array(asked)


def rosen3(x: NDArray[np.float64]) -> float:
    return float((1 - x[0]) ** 2 + 10 * (x[1] - x[0] ** 2) ** 2 + 0.5 * (x[2] - 0.3) ** 2)


def nm_points(x0: NDArray[np.float64], f, max_fev: float) -> tuple[list, NDArray[np.float64]]:
    steps = nelder_mead(x0, max_fev)
    points = []
    z = next(steps)
    try:
        while True:
            points.append(z.copy())
            z = steps.send(f(z))
    except StopIteration as stop:
        return points, stop.value


# ---------------------------------------------------------------- Nelder-Mead / GNM


def test_nelder_mead_matches_scipy_point_for_point() -> None:
    x0 = np.array([-1.2, 1.0, 0.0])  # the zero coordinate gets the 0.00025 edge
    seen: list[NDArray[np.float64]] = []
    scipy_result = minimize(
        lambda x: seen.append(np.array(x)) or rosen3(x),
        x0,
        method="Nelder-Mead",
        options={"maxfev": 10_000, "xatol": 1e-4, "fatol": 1e-4},
    )
    ours, best = nm_points(x0, rosen3, 10_000)
    assert scipy_result.status == 0  # stopped by the tolerances, as ours
    assert np.array_equal(np.array(ours), np.array(seen))
    assert np.array_equal(best, scipy_result.x)


def test_nelder_mead_checks_the_budget_only_between_iterations() -> None:
    """fminsearch may finish its last iteration past MaxFunEvals; scipy stops exactly."""
    x0 = np.array([-1.2, 1.0, 0.0])
    seen: list[NDArray[np.float64]] = []
    minimize(
        lambda x: seen.append(np.array(x)) or rosen3(x),
        x0,
        method="Nelder-Mead",
        options={"maxfev": 40},
    )
    ours, _ = nm_points(x0, rosen3, 40)
    assert len(seen) == 40 and 40 <= len(ours) <= 40 + 3
    assert np.array_equal(np.array(ours[:40]), np.array(seen))


def test_halton_points_are_scipys_unscrambled_sequence() -> None:
    assert first_primes(6) == [2, 3, 5, 7, 11, 13]
    for dim, start in [(3, 1), (10, 123_457), (17, 999_999)]:
        engine = qmc.Halton(dim, scramble=False)
        engine.fast_forward(start)
        assert np.array_equal(halton_points(dim, start, 40), engine.random(40))


def test_halton_search_uses_a_random_offset() -> None:
    bounds = np.array([[0.0, 2.0], [-1.0, 1.0], [3.0, 3.0]])
    opt = make_optimizer("halton", bounds, 25, np.random.default_rng(5))
    offset = int(np.random.default_rng(5).integers(0, 1_000_000))
    expected = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * halton_points(3, offset + 1, 25)
    asked = ask_all(opt, lambda x: 1.0, 25)
    assert np.array_equal(asked, expected) and opt.stopped


def test_gnm_alternates_halton_batches_and_local_runs_from_the_batch_best() -> None:
    lo, hi = np.array([0.0, -1.0]), np.array([2.0, 1.0])
    bounds = np.column_stack([lo, hi])

    def f(x: NDArray[np.float64]) -> float:
        return float(np.sum((x - [1.7, 0.6]) ** 2))

    # local_max_obj_eval = 3: each Nelder-Mead run is just its initial simplex (3 vertices).
    opt = make_optimizer("gnm", bounds, 100, np.random.default_rng(9), local_max_obj_eval=3)
    asked = ask_all(opt, f, 2 * (20 + 3))
    twin = np.random.default_rng(9)
    for batch in range(2):
        start = int(twin.integers(0, 1_000_000)) + 1 + 20 * batch
        halton = lo + (hi - lo) * halton_points(2, start, 20)
        block = asked[23 * batch : 23 * batch + 23]
        assert np.array_equal(block[:20], halton)
        x0 = halton[np.argmin([f(x) for x in halton])]  # the best of THIS batch
        np.testing.assert_allclose(block[20], x0, rtol=0, atol=1e-12)  # x(z(x0)) round trip
        z0 = np.arcsin(2 * (x0 - lo) / (hi - lo) - 1)
        for j in range(2):
            z = z0.copy()
            z[j] *= 1.05
            np.testing.assert_allclose(block[21 + j], lo + (hi - lo) * (np.sin(z) + 1) / 2)


def test_gnm_local_limit_is_half_the_budget() -> None:
    opt = make_optimizer("gnm", np.array([[0.0, 1.0]] * 3), 301, np.random.default_rng(0))
    assert opt.local_max_obj_eval == 150.5 and opt.num_quasi_rand_samples == 30


# ---------------------------------------------------------------- CMA-ES


@pytest.mark.parametrize(
    ("x0", "expected"),
    [("center", [3.5, 0.0, 7.0]), ("breach", [2.0, 0.0, 7.0]), ([4.0, 9.0, 7.0], [4.0, 1.0, 7.0])],
)
def test_cmaes_evaluates_its_initial_mean_first(x0: object, expected: list) -> None:
    bounds = np.array([[2.0, 5.0], [-1.0, 1.0], [7.0, 7.0]])
    opt = make_optimizer("cmaes", bounds, 100, np.random.default_rng(0), x0=x0)
    first = opt.ask(100)
    assert np.array_equal(first, [expected])
    opt.tell(first, np.ones(1))
    assert len(opt.ask(100)) == 4 + math.floor(3 * math.log(2))  # two free coordinates


def test_cmaes_flat_landscape_stops_after_three_generations_like_breach() -> None:
    bounds = np.array([[-100.0, 100.0]] * 10)  # wide enough that nothing is clipped
    opt = make_optimizer("cmaes", bounds, 300, np.random.default_rng(1))
    assert len(ask_all(opt, lambda x: 7.0, 300)) == 1 + 3 * 10 and opt.stopped


def test_cmaes_one_dimensional_search_grows_its_step_and_finds_the_minimum() -> None:
    """One free coordinate (LR's xpos0): the minimum lies at the box edge, so the step size
    must be free to grow past a third of the box (cmaes.m has no cap; pycma's crashed)."""
    bounds = np.array([[-5.0, 5.0]])
    opt = make_optimizer("cmaes", bounds, 300, np.random.default_rng(3))
    asked = ask_all(opt, lambda x: float(-abs(x[0])), 300)
    assert np.isclose(np.abs(asked[:, 0]).max(), 5.0)


def test_cmaes_ipop_restarts_double_the_population() -> None:
    bounds = np.array([[-100.0, 100.0]] * 10)
    opt = make_optimizer("cmaes", bounds, 10_000, np.random.default_rng(1), restarts=2)
    assert len(ask_all(opt, lambda x: 7.0, 10_000)) == 1 + 3 * (10 + 20 + 40) and opt.stopped


def test_cmaes_partial_population_and_global_random_state() -> None:
    """A population cut by max_n is finished by later asks; numpy's global RNG is not used."""
    bounds = np.array([[0.0, 1.0]] * 4)

    def history(cut: bool) -> NDArray[np.float64]:
        opt = make_optimizer("cmaes", bounds, 200, np.random.default_rng(4))
        asked = []
        while len(asked) < 60:
            np.random.seed(len(asked))  # noqa: NPY002  (other code using the global RNG)
            x = opt.ask(3 if cut else 100)
            asked.extend(x)
            opt.tell(x, np.sum((x - 0.8) ** 2, axis=1))
        return np.array(asked[:60])

    assert np.array_equal(history(True), history(False))


# ---------------------------------------------------------------- SA


def sa_reference(f, lo, hi, budget: int, seed: int) -> NDArray[np.float64]:
    """SA_Taliro's points as the reference's pseudo-code draws them (§3.4), all coordinates free."""
    rng = np.random.default_rng(seed)
    x = lo + (hi - lo) * rng.random(len(lo))
    points, fx = [x], f(x)
    beta, disp, n_t, n_a = -15.0, 0.75, 1, 1
    for _ in range(2, budget + 1):
        z = (x - lo) / (hi - lo)
        u = rng.standard_normal(len(z))
        u /= np.linalg.norm(u)
        ends = np.sort(np.stack([-z / u, (1 - z) / u]), axis=0)
        r0 = rng.uniform(-disp, disp)
        lam = ends[0].max() * r0 if r0 >= 0 else -ends[1].min() * r0
        xn = lo + (z + lam * u) * (hi - lo)
        points.append(xn)
        fn = f(xn)
        n_t += 1
        if fn <= fx or math.exp(beta * (fn - fx)) >= rng.random():
            x, fx, n_a = xn, fn, n_a + 1
        if n_t % 50 == 0:
            if n_a / n_t > 0.55:
                disp, beta, n_t, n_a = disp * 1.1, beta * 1.5, 0, 0
            elif n_a / n_t < 0.45:
                disp, beta, n_t, n_a = disp / 1.1, beta / 1.5, 0, 0
            disp = min(max(disp, 0.01), 0.99)
    return np.array(points)


@pytest.mark.parametrize("landscape", ["bowl", "flat"])
def test_sa_follows_the_reference_pseudo_code(landscape: str) -> None:
    lo, hi = np.array([-1.0, 0.0, 10.0]), np.array([1.0, 5.0, 20.0])

    def f(x: NDArray[np.float64]) -> float:
        return 2.0 if landscape == "flat" else float(np.sum(((x - lo) / (hi - lo) - 0.3) ** 2))

    opt = make_optimizer("sa", np.column_stack([lo, hi]), 400, np.random.default_rng(8))
    asked = ask_all(opt, f, 400)
    np.testing.assert_allclose(asked, sa_reference(f, lo, hi, 400, 8), rtol=0, atol=1e-12)
    assert opt.stopped


# ---------------------------------------------------------------- kriging


def kriging_data() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wiggly enough that the fitted correlation matrix is well conditioned (cond ~ 250)."""
    x = np.random.default_rng(0).random((30, 3)) * [1.0, 10.0, 0.1]
    return x, np.sin(12 * x[:, 0]) * np.cos(0.9 * x[:, 1]) + 20 * x[:, 2]


def test_likelihood_gradient() -> None:
    x, y = kriging_data()
    z = (x - x.min(0)) / np.ptp(x, axis=0)
    pairs = kriging._pairs(z)
    theta = np.array([2.0, 1.0, 0.5])
    _, grad = kriging._likelihood(theta, pairs, y, 1e-6)
    numeric = [
        (
            kriging._likelihood(theta + e, pairs, y, 1e-6)[0]
            - kriging._likelihood(theta - e, pairs, y, 1e-6)[0]
        )
        / 2e-6
        for e in np.eye(3) * 1e-6
    ]
    np.testing.assert_allclose(grad, numeric, rtol=1e-4)


def test_likelihood_matches_dense_formula() -> None:
    """The pairwise LAPACK likelihood against the dense textbook one."""
    x, y = kriging_data()
    z = (x - x.min(0)) / np.ptp(x, axis=0)
    theta, nugget = np.array([3.0, 0.2, 1.5]), 1e-6
    c = np.exp(-(((z[:, None] - z[None]) ** 2) @ theta)) + nugget * np.eye(len(y))
    one = np.ones(len(y))
    beta = one @ np.linalg.solve(c, y) / (one @ np.linalg.solve(c, one))
    sigma2 = (y - beta) @ np.linalg.solve(c, y - beta) / len(y)
    expected = len(y) * np.log(sigma2) + np.linalg.slogdet(c)[1]
    value, _ = kriging._likelihood(theta, kriging._pairs(z), y, nugget)
    assert value == pytest.approx(expected, rel=1e-9)


def test_kriging_prediction_formulas() -> None:
    x, y = kriging_data()
    model = kriging.fit_kriging(x, y, np.random.default_rng(0))
    assert np.all(model.theta >= 1e-3 * (1 - 1e-12))
    z = (x - x.min(0)) / np.ptp(x, axis=0)
    c = np.exp(-(((z[:, None] - z[None]) ** 2) @ model.theta)) + model.nugget * np.eye(len(y))
    one = np.ones(len(y))
    beta = one @ np.linalg.solve(c, y) / (one @ np.linalg.solve(c, one))
    query = np.random.default_rng(1).random((7, 3)) * [1.0, 10.0, 0.1]
    r = np.exp(
        -(((((query - x.min(0)) / np.ptp(x, axis=0))[:, None] - z[None]) ** 2) @ model.theta)
    )
    mu = beta + r @ np.linalg.solve(c, y - beta * one)
    c_inv_r = np.linalg.solve(c, r.T)
    s2 = model.sigma2 * (
        1
        - np.sum(r.T * c_inv_r, axis=0)
        + (1 - one @ c_inv_r) ** 2 / (one @ np.linalg.solve(c, one))
    )
    got_mu, got_s2 = model.predict(query)
    assert beta == pytest.approx(model.beta, rel=1e-6)
    np.testing.assert_allclose(got_mu, mu, rtol=1e-6)
    np.testing.assert_allclose(got_s2, np.maximum(s2, 0), rtol=1e-4, atol=1e-12)
    train_mu, train_s2 = model.predict(x)  # interpolates (up to the nugget)
    np.testing.assert_allclose(train_mu, y, atol=1e-3)
    assert np.all(train_s2 < 1e-3 * model.sigma2)


def test_expected_improvement_conventions() -> None:
    x, y = kriging_data()
    model = kriging.fit_kriging(x, y, np.random.default_rng(0))
    best = x[np.argmin(y)]
    query = np.vstack([best, best + 1e-3])
    ei, mu = kriging.expected_improvement(model, query)
    s = np.sqrt(model.predict(query)[1])
    assert ei[0] == pytest.approx(s[0] / math.sqrt(2 * math.pi))  # incumbent = mu there
    gain = y.min() - mu[1]
    expected = gain * norm.cdf(gain / s[1]) + s[1] * norm.pdf(gain / s[1])
    assert ei[1] == pytest.approx(expected)


def test_kriging_degenerate_data() -> None:
    x = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 1.0], [0.5, 1.0]])  # repeat, constant column
    model = kriging.fit_kriging(x, np.array([1.0, 1.0, 2.0, 0.5]), np.random.default_rng(0))
    assert model.nugget > 0 and np.all(np.isfinite(model.predict(x)[0]))
    flat = kriging.fit_kriging(x, np.full(4, 3.0), np.random.default_rng(0))
    ei, mu = kriging.expected_improvement(flat, np.array([[0.2, 1.0], [0.9, 1.0]]))
    np.testing.assert_allclose(mu, 3.0)
    assert np.all(ei == 0)


def test_kriging_retries_after_a_factorisation_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    x, y = kriging_data()
    real = kriging._likelihood
    thetas: list[NDArray[np.float64]] = []

    def failing(fail: Callable[[int], bool]):
        def likelihood(theta, *args):
            thetas.append(theta.copy())
            if fail(len(thetas)):
                raise kriging.LinAlgError("not positive definite")
            return real(theta, *args)

        return likelihood

    # One failure: SOAR's retry from theta ~ U(0, 1)^d with the floor 1e-4.
    monkeypatch.setattr(kriging, "_likelihood", failing(lambda n: n == 3))
    kriging.fit_kriging(x, y, np.random.default_rng(0))
    retry_start = np.random.default_rng(0).random(3)
    np.testing.assert_allclose(thetas[3], np.maximum(retry_start, 1e-4))
    # Both attempts fail (SOAR aborts): keep the best theta that factorised.
    thetas.clear()
    monkeypatch.setattr(kriging, "_likelihood", failing(lambda n: n >= 3))
    model = kriging.fit_kriging(x, y, np.random.default_rng(0))
    assert any(np.array_equal(model.theta, t) for t in thetas[:2])
    assert np.all(np.isfinite(model.predict(x)[0]))


# ---------------------------------------------------------------- SOAR


def test_soar_initial_design_and_first_trust_region() -> None:
    lo, hi = np.array([0.0, -5.0, 10.0]), np.array([1.0, 5.0, 12.0])
    opt = make_optimizer("soar", np.column_stack([lo, hi]), 200, np.random.default_rng(2))
    design = opt.ask(200)
    assert design.shape == (30, 3)  # n0 = 10 d
    strata = np.floor((design - lo) / (hi - lo) * 30)
    assert all(len(set(strata[:, j])) == 30 for j in range(3))  # a Latin hypercube
    opt.tell(design, np.sum(((design - lo) / (hi - lo) - 0.4) ** 2, axis=1))
    x0 = opt.ask(200)
    assert x0.shape == (1, 3)
    opt.tell(x0, np.ones(1))
    r = min(np.min(x0 - lo), np.min(hi - x0), 0.1)  # raw units: 10 % of the smallest range
    local = opt.ask(200)
    if r > 0.01:  # not a boundary restart (quirk (b))
        assert local.shape == (5 * 3 - 1, 3)
        assert np.all(np.abs(local - x0) <= r * (1 + 1e-12))


def test_soar_without_room_for_local_search_is_pure_crowded_ei() -> None:
    budget = 25  # n0 = 30 >= 25: n0 = max(15, 13), no local phase
    opt = make_optimizer("soar", np.array([[0.0, 1.0]] * 3), budget, np.random.default_rng(0))
    sizes = []
    while not opt.stopped:
        x = opt.ask(budget)
        sizes.append(len(x))
        opt.tell(x, np.sum((x - 0.3) ** 2, axis=1) + 0.1)
    assert sizes == [15] + [1] * 10


def test_soar_budget_counts_repeated_points() -> None:
    """The minimum sits on the box's edge, where clipped candidates repeat exactly; SOAR
    spends its budget on them as S-TaLiRo does instead of asking past it."""
    budget = 60
    opt = make_optimizer("soar", np.array([[-5.0, 5.0]]), budget, np.random.default_rng(0))
    asked, distinct = 0, set()
    while not opt.stopped:
        x = opt.ask(budget)
        asked += len(x)
        distinct.update(row.tobytes() for row in x)
        opt.tell(x, 1.0 - np.abs(x[:, 0]) / 5.0)
    assert len(distinct) < asked <= budget + 1
    assert opt.n_asked == asked and opt.n_distinct == len(distinct)


def test_soar_helpers() -> None:
    archive = np.array([[0.0, 0.0], [1.0, 3.0]])
    cd = _crowding_distance(np.array([[0.25, 2.0], [2.0, -1.0]]), np.sort(archive, axis=0))
    np.testing.assert_allclose(cd, [0.25 + 1.0, 1.0 + 1.0])
    ei = np.array([1.0, 0.5, 1.0, 0.2, 0.9])
    cd = np.array([0.1, 0.5, 0.3, 0.9, 0.2])
    assert sorted(_pareto(ei, cd)) == [1, 2, 3]
    np.testing.assert_array_equal(_finite([1.0, np.inf, 3.0]), [1.0, 3.0, 3.0])
    np.testing.assert_array_equal(_finite([np.inf, np.inf]), [0.0, 0.0])


# ---------------------------------------------------------------- nevergrad


def test_nevergrad_batches_of_num_workers() -> None:
    opt = make_optimizer(
        "ng:OnePlusOne",
        np.array([[0.0, 1.0], [2.0, 2.0]]),
        30,
        np.random.default_rng(0),
        num_workers=3,
    )
    x = opt.ask(30)
    assert x.shape == (3, 2) and np.all(x[:, 1] == 2.0)
    opt.tell(x, np.array([1.0, np.inf, 2.0]))
    assert len(opt.ask(2)) == 2
