"""apv-t: the plan against the card (collision-free by exact box geometry, arrival), the
kinematics against scipy, the closed loop's S1 over the RQ2 box, the entry's contract."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stlfalsify.errors import InputError, UnknownNameError
from stlfalsify.stl import robustness
from stlfalsify.systems import apv, apv_planner, make  # importing apv registers apv-t

PARAMS = apv.APVParams()
CORNERS = [(4.0, 12.0), (3.0, 11.0), (3.0, 13.0), (5.0, 11.0), (5.0, 13.0)]


@pytest.fixture(scope="module")
def bench():
    return make("apv-t")


@pytest.fixture(scope="module")
def traces(bench):
    """The trace of the nominal start and the RQ2 box corners (in ``CORNERS`` order)."""
    theta = np.array(CORNERS)
    return bench.system.simulate(bench.inputs.signals(theta, bench.system.times))


def ego_corners(pose, length=4.7, width=1.8, offset=1.4):
    """Corners (4, 2) of the ego box at the rear-axle pose ``(x, y, theta)``."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    cx, cy = x + offset * c, y + offset * s
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    return np.column_stack(
        [cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1]]
    )


def segment_distance(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return np.linalg.norm(p - (a + t * (b - a)))


def separated(p, q):
    """True when a separating axis (an edge normal of either convex polygon) exists."""
    for poly in (p, q):
        for i in range(len(poly)):
            edge = poly[(i + 1) % len(poly)] - poly[i]
            normal = np.array([-edge[1], edge[0]])
            if (p @ normal).max() < (q @ normal).min() or (q @ normal).max() < (p @ normal).min():
                return True
    return False


def polygon_distance(p, q):
    """Distance between two convex polygons (0 when they overlap)."""
    if not separated(p, q):
        return 0.0
    return min(
        segment_distance(v, b[i], b[(i + 1) % len(b)])
        for a, b in ((p, q), (q, p))
        for v in a
        for i in range(len(b))
    )


def obstacle_polygons():
    return [
        np.array([[cx - sx / 2, cy - sy / 2], [cx + sx / 2, cy - sy / 2],
                  [cx + sx / 2, cy + sy / 2], [cx - sx / 2, cy + sy / 2]])
        for sx, sy, cx, cy in apv.OBSTACLES
    ]  # fmt: skip


# -- kinematics -----------------------------------------------------------------------------


@pytest.mark.parametrize("v, delta", [(6.5, 0.7), (-5.5, -0.3), (3.0, 1e-6), (2.0, 0.0)])
def test_arc_step_is_the_bicycle_solution(v, delta):
    def rhs(_, s):
        return [v * np.cos(s[2]), v * np.sin(s[2]), v * np.tan(delta) / 2.8]

    x0 = [4.0, 12.0, 0.3]
    ref = solve_ivp(rhs, (0, 0.1), x0, rtol=1e-12, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(apv_planner.arc_step(*x0, v, delta, 0.1, 2.8), ref, atol=1e-9)


def test_sensitivities_match_finite_differences():
    rng = np.random.default_rng(1)
    u = np.column_stack([rng.uniform(-6, 6, 12), rng.uniform(-0.7, 0.7, 12)])
    x0 = np.array([4.0, 12.0, 0.0])
    xs, sens = apv_planner.rollout_sensitivities(x0, u, 0.1, 2.8)
    np.testing.assert_allclose(xs, apv_planner.rollout(x0, u, 0.1, 2.8))
    eps = 1e-6
    for col in (0, 7, 22):
        up = u.copy().ravel()
        up[col] += eps
        fd = (apv_planner.rollout(x0, up.reshape(u.shape), 0.1, 2.8) - xs) / eps
        np.testing.assert_allclose(sens[:, :, col], fd, atol=1e-4)


def test_discs_cover_the_ego_box():
    offsets, radius = apv_planner.disc_layout(4.7, 1.8, 1.4, 3)
    corners = ego_corners((0.0, 0.0, 0.0))
    for corner in corners:  # every corner of every slice is inside its disc
        assert min(np.hypot(corner[0] - o, corner[1]) for o in offsets) <= radius + 1e-12
    assert offsets[1] == pytest.approx(1.4)


# -- the plan -------------------------------------------------------------------------------


@pytest.mark.parametrize("start", [(4.0, 12.0), (3.0, 11.0), (5.0, 13.0)])
def test_plan_is_collision_free_by_box_geometry(start):
    xs = apv.plan_states(PARAMS, *start)
    obstacles = obstacle_polygons()
    clearance = min(
        polygon_distance(ego_corners(pose), obs) for pose in xs[1:] for obs in obstacles
    )
    assert clearance >= 0.1 - 1e-6  # the card's safety distance; MATLAB's plan: 0.1000


def test_nominal_plan_reaches_the_target_like_the_card():
    xs = apv.plan_states(PARAMS, 4.0, 12.0)
    u = apv.plan_inputs(PARAMS, 4.0, 12.0)
    err = xs[-1] - np.array([36.0, 45.0, np.pi / 2])
    # Card: final error (-0.0019 m, -0.0015 m, -0.1656 deg), final controls (-0.0045, 0.32 deg).
    assert np.all(np.abs(err[:2]) < 5e-3) and abs(np.degrees(err[2])) < 1.0
    assert np.all(np.abs(u) <= PARAMS.u_max() + 1e-12)
    assert xs[:, 1].max() == pytest.approx(45.0, abs=0.1)  # y rises from 12 to 45
    assert np.degrees(xs[20:50, 2]).max() > 70.0  # up the left corridor, heading north
    assert np.abs(u[:, 1]).max() == pytest.approx(np.pi / 4)  # steering saturates


def test_replans_arrive_too():
    for start in CORNERS[1:]:
        xs = apv.plan_states(PARAMS, *start)
        np.testing.assert_allclose(xs[-1], [36.0, 45.0, np.pi / 2], atol=0.05)


# -- the closed loop ------------------------------------------------------------------------


def test_s1_holds_at_the_nominal_start_and_the_box_corners(bench, traces):
    # Paper: APV-T satisfies S1 (RQ1) and is not falsified (Table 3).
    assert np.all(robustness(bench.spec("S1"), traces) > 0)
    assert np.all(robustness(bench.spec("S1-rq2"), traces) > 0)
    np.testing.assert_allclose(traces["x"][:, -1], 36.0, atol=0.05)
    np.testing.assert_allclose(traces["y"][:, -1], 45.0, atol=0.05)


def test_outputs_follow_the_card(bench, traces):
    t = bench.system.times
    assert t.size == 121 and t[-1] == pytest.approx(12.0)
    xs = apv.plan_states(PARAMS, 4.0, 12.0)
    idx = np.minimum(np.arange(121) + 1, 100)  # the plan at min(t + 0.1, 10)
    np.testing.assert_allclose(traces["x_ref"][0], xs[idx, 0])
    np.testing.assert_allclose(traces["theta_ref"][0], xs[idx, 2])
    np.testing.assert_allclose(traces["y_error"], np.abs(traces["y_ref"] - traces["y"]))
    assert np.all(np.abs(traces["v"]) <= 6.5) and np.all(np.abs(traces["delta"]) <= np.pi / 4)
    np.testing.assert_allclose(traces["x"][:, 0], [c[0] for c in CORNERS])
    assert np.all(traces["theta"][:, 0] == 0.0)


def test_contract(bench):
    t = bench.system.times
    u = bench.inputs.signals(np.array([[4.0, 12.0]]), t).copy()
    u[0, 5, 0] = 4.5
    with pytest.raises(InputError):
        bench.system.simulate(u)
    with pytest.raises(UnknownNameError):
        make("apv-t", wheel_base=3.0)
    with pytest.raises(ValueError):
        apv.APVParams(n_discs=1)
    assert make("apv-t", xpos_max=4.5).inputs.bounds[0, 1] == 4.5


def test_ocp_qp_matches_the_dense_qp_solver():
    """The Riccati interior-point SCP subproblem against solve_qp on the condensed QP."""
    from stlfalsify.systems.controllers.qp import solve_qp

    rng = np.random.default_rng(2)
    n = 12
    u = np.column_stack([rng.uniform(1, 5, n), rng.uniform(-0.5, 0.5, n)])
    x0 = np.array([4.0, 12.0, 0.3])
    xs, sens = apv_planner.rollout_sensitivities(x0, u, 0.1, 2.8)
    a_mat, b_mat = np.empty((n, 3, 3)), np.empty((n, 3, 2))
    apv_planner._linearise(x0, u, 0.1, 2.8, np.empty((n + 1, 3)), a_mat, b_mat)
    qd = np.tile([2.0, 1.0, 0.5], (n + 1, 1))
    qg = rng.normal(size=(n + 1, 3))
    rd, rg = np.full((n, 2), 0.1), rng.normal(size=(n, 2))
    lo, hi = np.full((n, 2), -0.3), np.full((n, 2), 0.2)
    g, gmat = np.array([[0.0]] * (n + 1)), np.zeros((n + 1, 1, 3))
    g[n, 0], gmat[n, 0] = -0.05, [1.0, 0.0, 0.0]  # dX_n[0] >= 0.05
    count = np.zeros(n + 1, np.int64)
    count[n] = 1
    dx, du = np.zeros((n + 1, 3)), np.zeros((n, 2))
    ok, _ = apv_planner.ocp_qp(a_mat, b_mat, qd, qg, rd, rg, lo, hi, g, gmat, count, 1e3, 60,
                               1e-12, dx, du)  # fmt: skip
    assert ok
    s = sens[1:]
    hess = np.einsum("ika,ik,ikb->ab", s, qd[1:], s) + np.diag(rd.ravel())
    grad = np.einsum("ika,ik->a", s, qg[1:]) + rg.ravel()
    z, _, status, _ = solve_qp(hess, grad, lo.ravel(), hi.ravel(), -sens[n, :1], g[n],
                               np.zeros(2 * n + 1, np.int64), 500)  # fmt: skip
    assert status == 1
    np.testing.assert_allclose(du.ravel(), z, atol=1e-6)
    np.testing.assert_allclose(dx, np.einsum("ika,a->ik", sens, z), atol=1e-6)
