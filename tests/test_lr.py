"""lr-t: the rocket against the LR card and scipy, the planner's constraints, the lander, the
closed loop on the RQ1 starts, and the contract."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from stlfalsify.errors import InputError, UnknownNameError
from stlfalsify.stl import robustness
from stlfalsify.systems import lr, make  # importing lr registers lr-t
from stlfalsify.systems import lr_planner as planner

PARAMS = lr.LRParams()
MODEL = PARAMS.model()
G = 9.806


def rocket_rhs(_t, s, u1, u2, m=1.0, l2=5.0, inertia=50.0):
    """The card's §4 equations, written out independently of the package."""
    x, y, th, dx, dy, dth = s
    return [dx, dy, dth, -np.sin(th) * (u1 + u2) / m, np.cos(th) * (u1 + u2) / m - G,
            l2 * (u2 - u1) / inertia]  # fmt: skip


def scipy_rollout(x0, thrusts, ts=0.2):
    """States at the sample instants under ZOH ``thrusts`` (n, 2), by solve_ivp (DOP853)."""
    states = [np.asarray(x0, float)]
    for u1, u2 in thrusts:
        sol = solve_ivp(rocket_rhs, (0, ts), states[-1], "DOP853", args=(u1, u2),
                        rtol=1e-12, atol=1e-12)  # fmt: skip
        states.append(sol.y[:, -1])
    return np.array(states)


def simulate(bench, xpos0):
    return bench.system.simulate(
        bench.inputs.signals(np.asarray(xpos0, float).reshape(-1, 1), bench.system.times)
    )


@pytest.fixture(scope="module")
def wide():
    """lr-t with the RQ1 start range, x0 in [-10, 10]."""
    return make("lr-t", xpos0_min=-10.0, xpos0_max=10.0)


# -- plant -----------------------------------------------------------------------------------


def test_model_is_the_cards_and_hover_is_an_equilibrium():
    assert MODEL.tolist() == [1.0, 5.0, 9.806, 50.0]  # I = 0.5 m L1^2 = 50
    out = np.empty(6)
    state = np.array([1.0, 20.0, 0.3, 0.5, -1.0, 0.2])
    planner.dynamics(state, 2.0, 7.0, MODEL, out)
    np.testing.assert_allclose(out, rocket_rhs(0, state, 2.0, 7.0), rtol=1e-15)
    hover = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    after = planner.rk4_interval(hover, G / 2, G / 2, MODEL, 0.2, 4)
    np.testing.assert_allclose(after, hover, atol=1e-14)


def test_rk4_matches_solve_ivp_and_converges():
    rng = np.random.default_rng(0)
    thrusts = rng.uniform(0.0, 8.0, (75, 2))
    x0 = [3.0, 60.0, 0.0, 0.0, 0.0, 0.0]
    ref = scipy_rollout(x0, thrusts)
    errors = []
    for k in (1, 2, 4):
        ours = planner.rollout(np.array(x0), thrusts, MODEL, 0.2, k)
        errors.append(np.abs(ours - ref).max())
    assert errors[2] < 1e-5 * np.abs(ref).max()  # the default substeps = 4
    assert errors[1] / errors[2] > 10  # fourth order: about 16x per halving of h


def test_rk4_sensitivities_are_the_derivatives_of_the_map():
    x = np.array([1.0, 30.0, 0.2, -0.5, -3.0, 0.1])
    u = (3.0, 6.5)
    sens = np.empty((6, 8))
    planner.rk4_interval_sens(x, *u, MODEL, 0.2, 4, sens)
    eps = 1e-6
    for j in range(8):
        dxp, dxm = x.copy(), x.copy()
        up, um = list(u), list(u)
        if j < 6:
            dxp[j] += eps
            dxm[j] -= eps
        else:
            up[j - 6] += eps
            um[j - 6] -= eps
        fd = (
            planner.rk4_interval(dxp, *up, MODEL, 0.2, 4)
            - planner.rk4_interval(dxm, *um, MODEL, 0.2, 4)
        ) / (2 * eps)
        np.testing.assert_allclose(sens[:, j], fd, atol=1e-8)


# -- planner ---------------------------------------------------------------------------------


# +-0.004 m stopped at the iteration limit (a NaN trace, "falsified" by SA in RQ2) while
# only accepted steps could end the search
@pytest.mark.parametrize("xpos0", [-5.0, -1.3, -0.004, 0.0, 0.00398, 2.0, 5.0, 10.0])
def test_plan_lands_within_constraints(xpos0):
    xs, u, status, _ = lr.solve_plan(PARAMS, xpos0)
    assert status == planner.PLAN_CONVERGED
    assert xs.shape == (51, 6) and u.shape == (50, 2)
    np.testing.assert_allclose(xs[0], [xpos0, 60, 0, 0, 0, 0])
    assert np.abs(xs[-1] - lr.LANDED).max() < 1e-6
    assert xs[1:, 1].min() >= 10.0 - 1e-9
    assert u.min() >= 0.0 and u.max() <= 8.0
    # Fuel: vertical momentum balance, sum(T cos theta) Ts = g N Ts, bounds it below by m g N.
    fuel_bound = 1.0 * G * 50
    assert fuel_bound * (1 - 1e-6) <= u.sum() <= fuel_bound * 1.003
    # The plan is a trajectory of the true dynamics (an independent integrator).
    np.testing.assert_allclose(scipy_rollout(xs[0], u), xs, atol=1e-5)


def test_vertical_plan_uses_exactly_the_hover_impulse_and_is_mirror_symmetric():
    xs, u, _, _ = lr.solve_plan(PARAMS, 0.0)
    assert u.sum() == pytest.approx(G * 50, rel=1e-9)
    np.testing.assert_allclose(u[:, 0], u[:, 1], atol=1e-9)
    xl, ul, _, _ = lr.solve_plan(PARAMS, -3.0)
    xr, ur, _, _ = lr.solve_plan(PARAMS, 3.0)
    np.testing.assert_allclose(ul, ur[:, ::-1], atol=1e-7)
    np.testing.assert_allclose(xl[:, [0, 2, 3, 5]], -xr[:, [0, 2, 3, 5]], atol=1e-7)


def test_infeasible_plan_gives_a_nan_trace():
    # At Ts = 0.1 the 50-interval plan lasts 5 s; braking from a 60 m rest with at most
    # 2 * 8 N needs 5.13 s, so no plan exists.
    bench = make("lr-t", Ts=0.1)
    tr = simulate(bench, [1.0])
    assert np.all(tr["plan_ok"] == 0.0) and np.all(np.isnan(tr["x_error"]))
    with pytest.warns(Warning):
        assert robustness(bench.spec("S1"), tr)[0] == -np.inf
    ok = make("lr-t", Ts=0.1, planner_intervals=100)
    assert robustness(ok.spec("S1"), simulate(ok, [1.0]))[0] > 0.45


# -- lander ----------------------------------------------------------------------------------


def test_lander_qp_matches_the_nonlinear_multistage_optimum():
    """Mid-flight, the LTV QP's moves agree with the minimiser of the card's cost over the
    nonlinear prediction (scipy, bounds only: the height rows are inactive there)."""
    xs, u, _, _ = lr.solve_plan(PARAMS, 4.0)
    k = 12
    x = xs[k] + np.array([0.3, -0.4, 0.02, 0.1, 0.2, -0.01])
    ref = xs[k : k + 11]
    u_prev = u[k - 1]

    def cost(z):
        moves = z.reshape(10, 2)
        pred = planner.rollout(x, moves, MODEL, 0.2, 4)
        du = np.diff(np.vstack([u_prev, moves]), axis=0)
        w = 0.1 * np.arange(1, 11)
        return np.sum((pred[1:] - ref[1:]) ** 2) + np.sum(w[:, None] * du**2)

    best = minimize(cost, u[k : k + 10].ravel(), method="L-BFGS-B", bounds=[(0, 8)] * 20,
                    options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 2000})  # fmt: skip
    z, ok = lr._lander_qp(
        x, best.x.reshape(10, 2), u_prev, ref, MODEL, 0.2, 4, np.array([1.0, 0.1]),
        np.array([0.0, 8.0, 10.0]), True, np.zeros(21, np.int64),
    )  # fmt: skip
    assert ok
    np.testing.assert_allclose(z.ravel(), best.x, atol=2e-3)


# -- closed loop -----------------------------------------------------------------------------


def test_rq1_integer_starts_satisfy_s1(wide):
    """Paper RQ1: LR-T satisfies S1. Here on the card's integer starts -10..10 (a subset)."""
    starts = [-10.0, -7.0, -4.0, -1.0, 0.0, 2.0, 5.0, 8.0, 10.0]
    tr = simulate(wide, starts)
    assert np.all(tr["plan_ok"] == 1.0)
    assert np.all(robustness(wide.spec("S1"), tr) > 0.45)
    assert np.all(robustness(wide.spec("S1-rq2"), tr) > 0.95)
    assert np.all(robustness(wide.spec("S5"), tr) > 0)  # it moves at >= 0.1 m/s
    np.testing.assert_allclose(tr["y"][:, -1], 10.0, atol=1e-3)  # landed
    np.testing.assert_allclose(tr["x"][:, -1], 0.0, atol=5e-3)


def test_error_outputs_follow_the_plan_and_hold_its_last_point():
    bench = make("lr-t")
    tr = simulate(bench, [-4.5])
    xs, _, _, _ = lr.solve_plan(bench.params, -4.5)
    t = bench.system.times
    index = np.minimum(np.floor(t / 0.2 + 1e-9).astype(int), 50)
    np.testing.assert_allclose(tr["x_ref"][0], xs[index, 0])
    np.testing.assert_allclose(tr["y_ref"][0, t >= 10], 10.0)
    np.testing.assert_allclose(tr["x_error"][0], np.abs(xs[index, 0] - tr["x"][0]))
    np.testing.assert_allclose(tr["theta_error"][0], np.abs(xs[index, 2] - tr["theta"][0]))
    np.testing.assert_allclose(tr["v"][0], np.hypot(tr["dx"][0], tr["dy"][0]))
    assert tr["u1"].min() >= 0.0 and tr["u2"].max() <= 8.0
    assert tr["x"][0, 0] == -4.5 and tr["y"][0, 0] == 60.0


def test_closed_loop_is_mirror_symmetric():
    bench = make("lr-t")
    tr = simulate(bench, [-2.5, 2.5])
    np.testing.assert_allclose(tr["x"][0], -tr["x"][1], atol=1e-9)
    np.testing.assert_allclose(tr["u1"][0], tr["u2"][1], atol=1e-9)


# -- contract --------------------------------------------------------------------------------


def test_specs_and_registration():
    bench = make("lr-t")
    assert bench.system.times.size == 76 and bench.system.dt == 0.2
    assert bench.spec_texts["S1-rq2"] == "alw_[14.8,15](x_error[t] < 1 and y_error[t] < 1)"
    assert set(bench.spec_texts) == {"S1", "S1-rq2", "S2", "S5"}
    assert bench.inputs.bounds.tolist() == [[-5.0, 5.0]]
    with pytest.raises(UnknownNameError):
        make("lr-t", mass_kg=2.0)
    with pytest.raises(ValueError):
        make("lr-t", substeps=0)


def test_bad_inputs_raise_input_error():
    bench = make("lr-t")
    u = bench.inputs.signals(np.array([[1.0]]), bench.system.times)
    u[0, 5, 0] = 2.0
    with pytest.raises(InputError, match="constant"):
        bench.system.simulate(u)
    u[0, :, 0] = np.nan
    with pytest.raises(InputError, match="finite"):
        bench.system.simulate(u)
