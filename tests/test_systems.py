"""System builders, the benchmark registry and the demo-tank entry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numba import njit

from stlfalsify.errors import (
    SimulationError,
    STLSyntaxError,
    UnknownNameError,
    UnknownSignalError,
)
from stlfalsify.signals import Constant, InputError, InputSignal, InputSpec, PiecewiseConstant
from stlfalsify.stl import robustness
from stlfalsify.systems import (
    Benchmark,
    System,
    black_box,
    list_benchmarks,
    make,
    ode_system,
    register,
    step_system,
)
from stlfalsify.systems import agents as agents_module
from stlfalsify.systems import registry as registry_module
from stlfalsify.systems.base import time_grid
from stlfalsify.systems.demo import TankParams
from stlfalsify.systems.registry import params_factory

U = [InputSignal("u", -1.0, 1.0)]
RNG = np.random.default_rng(7)


def random_u(system, batch=5):
    """Piecewise-constant random inputs on the system's grid, (B, n, m)."""
    spec = InputSpec.uniform(system.inputs, PiecewiseConstant(4))
    b = spec.bounds
    return spec.signals(RNG.uniform(b[:, 0], b[:, 1], (batch, spec.dim)), system.times)


def exact_decay(u, x0, times):
    """Exact solution of dx/dt = -x + u with u held on every grid interval."""
    x = np.empty(u.shape[:2])
    x[:, 0] = x0
    decay = np.exp(-np.diff(times))
    for k in range(times.size - 1):
        x[:, k + 1] = u[:, k] + (x[:, k] - u[:, k]) * decay[k]
    return x


# -- callables used below: numba (one trace) and plain Python (batched) -------------------


@njit(cache=True)
def decay_rhs(t, x, a, u):
    return -x + u[0]


def decay_rhs_py(t, x, a, u):
    return -x + u[..., :1]


@njit(cache=True)
def integrator_rhs(t, x, a, u):
    return a.copy()


@njit(cache=True)
def p_controller(t, x, u):
    return -2.0 * x


def integrator_rhs_py(t, x, a, u):
    return a


def p_controller_py(t, x, u):
    return -2.0 * x


@njit(cache=True)
def geometric_step(k, x, u):
    y = np.empty(2)
    y[0] = x[0]
    y[1] = k * 1.0
    return 0.5 * x + u[0], y


def geometric_step_py(k, x, u):
    return 0.5 * x + u[:, :1], np.stack([x[:, 0], np.full(x.shape[0], float(k))], axis=1)


# -- grid and protocol --------------------------------------------------------------------


def test_time_grid():
    t = time_grid(20.0, 0.1)
    assert t.size == 201 and t[0] == 0.0 and abs(t[-1] - 20.0) < 1e-12
    assert time_grid(50, 0.05).size == 1001
    for horizon, dt in [(20.0, 0.3), (0.0, 0.1), (1.0, -0.1), (1.0, np.nan)]:
        with pytest.raises(ValueError):
            time_grid(horizon, dt)


def test_builders_satisfy_the_protocol():
    sys_ = ode_system(decay_rhs, {"x": 0.0}, None, U, ["x"], 1.0, 0.1)
    assert isinstance(sys_, System)
    assert sys_.inputs == tuple(U) and sys_.outputs == ("x",)
    assert (sys_.horizon, sys_.dt, sys_.times.size) == (1.0, 0.1, 11)
    assert "inputs (u) -> outputs (x)" in repr(sys_)


# -- ode_system ---------------------------------------------------------------------------


@pytest.mark.parametrize("rhs", [decay_rhs, decay_rhs_py], ids=["numba", "numpy"])
def test_rk4_against_exact_solution(rhs):
    system = ode_system(rhs, {"x": 0.3}, None, U, ["x"], 10.0, 0.1)
    u = random_u(system)
    trace = system.simulate(u)
    exact = exact_decay(u[:, :, 0], 0.3, system.times)
    np.testing.assert_allclose(trace["x"], exact, atol=1e-6)  # RK4: O(h^4)
    np.testing.assert_array_equal(trace["u"], u[:, :, 0])  # inputs are in the trace
    fine = ode_system(rhs, {"x": 0.3}, None, U, ["x"], 10.0, 0.1, substeps=4)
    np.testing.assert_allclose(fine.simulate(u)["x"], exact, atol=1e-6 / 4**4)


def test_numba_and_numpy_paths_agree_and_batch_equals_one_by_one():
    fast = ode_system(decay_rhs, {"x": 0.3}, None, U, ["x"], 10.0, 0.1)
    slow = ode_system(decay_rhs_py, {"x": 0.3}, None, U, ["x"], 10.0, 0.1)
    u = random_u(fast, batch=6)
    batched = fast.simulate(u)["x"]
    np.testing.assert_allclose(slow.simulate(u)["x"], batched, rtol=0, atol=1e-13)
    for b in range(6):
        np.testing.assert_array_equal(fast.simulate(u[b : b + 1])["x"][0], batched[b])


@pytest.mark.parametrize("method", ["scipy", "BDF", "RK45"])
def test_solve_ivp_against_exact_solution(method):
    system = ode_system(
        decay_rhs_py,
        {"x": 0.3},
        None,
        U,
        ["x"],
        5.0,
        0.1,
        method=method,
        ivp_options={"rtol": 1e-9, "atol": 1e-11},
    )
    u = random_u(system, batch=2)
    exact = exact_decay(u[:, :, 0], 0.3, system.times)
    np.testing.assert_allclose(system.simulate(u)["x"], exact, atol=1e-7)


@pytest.mark.parametrize(
    ("rhs", "controller"),
    [(integrator_rhs, p_controller), (integrator_rhs_py, p_controller_py)],
    ids=["numba", "numpy"],
)
def test_controller_zero_order_hold(rhs, controller):
    # dx/dt = a with a = -2 x sampled every controller_dt: exact x_{j+1} = (1 - 2 cdt) x_j
    outputs = {"x": lambda t, x, a, u: x[..., 0], "a": lambda t, x, a, u: a[..., 0]}
    u = np.zeros((1, 11, 1))
    for cdt, factor in [(0.1, 0.8), (0.2, 0.6), (0.05, 0.9**2)]:
        sys_ = ode_system(rhs, [1.0], controller, U, outputs, 1.0, 0.1, controller_dt=cdt)
        tr = sys_.simulate(u)
        if cdt == 0.2:  # held over two samples
            np.testing.assert_allclose(tr["x"][0, ::2], 0.6 ** np.arange(6), rtol=1e-12)
            np.testing.assert_allclose(tr["a"][0, 1::2], tr["a"][0, ::2][:5], rtol=1e-12)
        else:
            np.testing.assert_allclose(tr["x"][0], factor ** np.arange(11), rtol=1e-12)
        np.testing.assert_allclose(tr["a"][0, 0], -2.0)
    with pytest.raises(ValueError, match="integer multiples"):
        ode_system(rhs, [1.0], controller, U, outputs, 1.0, 0.1, controller_dt=0.25)


def test_controller_with_solve_ivp():
    outputs = {"x": lambda t, x, a, u: x[..., 0]}
    sys_ = ode_system(
        integrator_rhs_py,
        [1.0],
        p_controller_py,
        U,
        outputs,
        1.0,
        0.1,
        method="LSODA",
        controller_dt=0.2,
    )
    x = sys_.simulate(np.zeros((2, 11, 1)))["x"]
    np.testing.assert_allclose(x[:, ::2], np.tile(0.6 ** np.arange(6), (2, 1)), rtol=1e-6)


def test_initial_state_from_an_input():
    inputs = [InputSignal("x_init", 0.0, 5.0), *U]
    spec = InputSpec([(inputs[0], Constant()), (inputs[1], PiecewiseConstant(1))])
    for rhs in (njit(cache=True)(_decay_second_input), _decay_second_input):
        sys_ = ode_system(rhs, {"x": "x_init"}, None, inputs, ["x"], 2.0, 0.1)
        u = spec.signals([[2.0, 0.0], [4.0, 0.0]], sys_.times)
        x = sys_.simulate(u)["x"]
        np.testing.assert_allclose(x, [[2.0], [4.0]] * np.exp(-sys_.times), rtol=5e-6)


def _decay_second_input(t, x, a, u):
    return -x + u[..., 1:2]


def test_divergence_is_kept_not_raised():
    blow_up = njit(cache=True)(_square)
    for rhs, method in [(blow_up, "rk4"), (_square, "rk4"), (_square, "LSODA")]:
        sys_ = ode_system(rhs, {"x": 1.0}, None, U, ["x"], 3.0, 0.1, method=method)
        x = sys_.simulate(np.zeros((2, 31, 1)))["x"]
        assert np.isfinite(x[:, :5]).all() and not np.isfinite(x[:, -1]).any()


def _square(t, x, a, u):
    return x * x


def test_ode_system_errors():
    with pytest.raises(ValueError, match="not states"):
        ode_system(decay_rhs, {"x": 0.0}, None, U, ["y"], 1.0, 0.1)
    with pytest.raises(ValueError, match="mapping"):
        ode_system(decay_rhs, [0.0], None, U, ["x"], 1.0, 0.1)
    with pytest.raises(ValueError, match="unknown input 'w'"):
        ode_system(decay_rhs, {"x": "w"}, None, U, ["x"], 1.0, 0.1)
    with pytest.raises(TypeError, match="both"):
        ode_system(integrator_rhs, [1.0], p_controller_py, U, {"x": _square}, 1.0, 0.1)
    with pytest.raises(ValueError, match="unknown method 'euler'"):
        ode_system(decay_rhs, {"x": 0.0}, None, U, ["x"], 1.0, 0.1, method="euler")
    with pytest.raises(ValueError, match="distinct"):
        ode_system(decay_rhs, {"u": 0.0}, None, U, ["u"], 1.0, 0.1)
    wrong = ode_system(lambda t, x, a, u: x[:, :1], [0.0, 0.0], None, U, {"x": _square}, 1, 0.1)
    with pytest.raises(SimulationError, match=r"rhs returned shape \(2, 1\); expected \(2, 2\)"):
        wrong.simulate(np.zeros((2, 11, 1)))
    ok = ode_system(decay_rhs, {"x": 0.0}, None, U, ["x"], 1.0, 0.1)
    with pytest.raises(InputError, match=r"expected \(B, 11, 1\)"):
        ok.simulate(np.zeros((11, 1)))


# -- step_system --------------------------------------------------------------------------


@pytest.mark.parametrize("step", [geometric_step, geometric_step_py], ids=["numba", "numpy"])
def test_step_system(step):
    sys_ = step_system(step, [1.0], U, ["x", "k"], 2.0, 0.1)
    u = random_u(sys_, batch=4)
    tr = sys_.simulate(u)
    x = np.empty((4, 21))
    x[:, 0] = 1.0
    for k in range(20):
        x[:, k + 1] = 0.5 * x[:, k] + u[:, k, 0]
    np.testing.assert_allclose(tr["x"], x, rtol=1e-14)
    np.testing.assert_array_equal(tr["k"], np.tile(np.arange(21.0), (4, 1)))
    np.testing.assert_array_equal(sys_.simulate(u[2:3])["x"][0], tr["x"][2])


def test_step_system_errors():
    sys_ = step_system(geometric_step_py, [1.0], U, ["x"], 1.0, 0.1)
    with pytest.raises(SimulationError, match=r"y \(3, 2\).*expected .*\(3, 1\)"):
        sys_.simulate(np.zeros((3, 11, 1)))
    bad = step_system(lambda k, x, u: x, [1.0], U, ["x"], 1.0, 0.1)
    with pytest.raises(SimulationError, match=r"\(x_next, y\)"):
        bad.simulate(np.zeros((1, 11, 1)))


# -- black_box ----------------------------------------------------------------------------


def running_mean(times, u):
    return {"mean": np.cumsum(u[:, 0]) / np.arange(1, times.size + 1), "t2": times**2}


def test_black_box_batches_one_by_one():
    sys_ = black_box(running_mean, U, ["mean", "t2"], 1.0, 0.1)
    assert sys_.name == "running_mean"
    u = random_u(sys_, batch=3)
    tr = sys_.simulate(u)
    assert tr.batch_size == 3 and set(tr) == {"mean", "t2", "u"}
    for b in range(3):
        np.testing.assert_allclose(tr["mean"][b], running_mean(sys_.times, u[b])["mean"])
    np.testing.assert_allclose(tr["t2"][1], sys_.times**2)


def test_black_box_error_messages():
    def missing(times, u):
        return {"mean": u[:, 0]}

    def short(times, u):
        return {"mean": u[:-1, 0], "t2": times}

    def broken(times, u):
        if u[0, 0] > 0.5:
            raise RuntimeError("solver diverged")
        return running_mean(times, u)

    u = np.zeros((3, 11, 1))
    cases = [
        (missing, r"'missing': missing outputs t2 \(declared: mean, t2\)"),
        (short, r"output 'mean' has shape \(10,\); expected \(11,\)"),
        (lambda times, u: [1, 2], "expected a dict"),
    ]
    for fn, message in cases:
        with pytest.raises(SimulationError, match=message):
            black_box(fn, U, ["mean", "t2"], 1.0, 0.1).simulate(u)
    extra = black_box(lambda t, u: {**running_mean(t, u), "H": t}, U, ["mean", "t2"], 1.0, 0.1)
    with pytest.raises(SimulationError, match="unexpected outputs H"):
        extra.simulate(u)
    u[2] = 1.0
    with pytest.raises(SimulationError, match="'broken' failed on trace 2: RuntimeError"):
        black_box(broken, U, ["mean", "t2"], 1.0, 0.1, name="broken").simulate(u)


def test_nan_output_kept():
    sys_ = black_box(lambda t, u: {"y": np.full(t.size, np.nan)}, U, ["y"], 1.0, 0.1)
    assert np.isnan(sys_.simulate(np.zeros((2, 11, 1)))["y"]).all()


# -- registry -----------------------------------------------------------------------------


@pytest.fixture
def clean_registry(monkeypatch):
    monkeypatch.setattr(registry_module, "_REGISTRY", dict(registry_module._REGISTRY))


def _toy_factory(gain: float = 1.0, *, horizon: float = 1.0) -> Benchmark:
    system = black_box(lambda t, u: {"y": gain * u[:, 0]}, U, ["y"], horizon, 0.1)
    return Benchmark(
        id="toy",
        system=system,
        inputs=InputSpec.uniform(system.inputs, PiecewiseConstant(2)),
        spec_texts={"S1": "alw_[0,1](y[t] <= 0.5)", "bad": "alw_[0,1](z[t] <= 0)"},
    )


def test_registry_ids_and_duplicates(clean_registry):
    for good in ("toy-td3", "toy-hr0.1", "0x", "wt.2"):
        register(good, _toy_factory)
    for bad in ("ACC", "-acc", ".x", "a b", "", "acc_td3"):
        with pytest.raises(ValueError, match="invalid benchmark id"):
            register(bad, _toy_factory)
    with pytest.raises(ValueError, match="already registered"):
        register("toy-td3", _toy_factory)
    register("toy-td3", _toy_factory, overwrite=True)
    assert {"toy-td3", "toy-hr0.1", "demo-tank"} <= set(list_benchmarks())
    assert list_benchmarks() == sorted(list_benchmarks())


def test_make_errors_and_overrides(clean_registry):
    register("toy-2", _toy_factory)
    with pytest.raises(
        UnknownNameError,
        match=r"unknown benchmark 'nope'; choose one of: .*demo-tank.*toy-2",
    ):
        make("nope")
    bench = make("toy-2", gain=3.0, horizon=2.0)
    assert bench.id == "toy-2"  # the registry id wins
    assert bench.system.horizon == 2.0
    np.testing.assert_allclose(bench.system.simulate(np.ones((1, 21, 1)))["y"], 3.0)
    with pytest.raises(UnknownNameError, match=r"unknown toy-2 parameter 'gian'.*gain, horizon"):
        make("toy-2", gian=2.0)
    with pytest.raises(UnknownNameError, match="unknown demo-tank parameter 'inflow'.*inflow_max"):
        make("demo-tank", inflow=2.0)
    register("not-a-bench", lambda: 42)
    with pytest.raises(TypeError, match="not Benchmark"):
        make("not-a-bench")


@dataclasses.dataclass(frozen=True)
class _ToyParams:
    gain: float = 1.0


def test_params_factory_and_register_trained(clean_registry, monkeypatch):
    built = []

    def build(p: _ToyParams) -> Benchmark:
        built.append(p)
        return _toy_factory(p.gain)

    factory = params_factory("toy-p", _ToyParams, build)
    register("toy-p", factory)
    assert make("toy-p", gain=4.0).id == "toy-p" and built == [_ToyParams(4.0)]
    with pytest.raises(UnknownNameError, match=r"unknown toy-p parameter 'gian'.*gain"):
        make("toy-p", gian=1.0)
    assert "_ToyParams" in factory.__doc__

    monkeypatch.setattr(agents_module, "available_agents", lambda: ["toy-ddpg", "toy-td3"])
    entries = {id: factory for id in ("toy-ddpg", "toy-sac")}
    assert agents_module.register_trained(entries) == ["toy-ddpg"]
    hybrids = {"toy-hs": factory, "toy-ha": factory}
    assert agents_module.register_trained(hybrids, needs=["toy-ddpg", "toy-sac"]) == []
    assert agents_module.register_trained(hybrids, needs=["toy-ddpg", "toy-td3"]) == [
        "toy-hs",
        "toy-ha",
    ]
    assert {"toy-ddpg", "toy-hs", "toy-ha"} <= set(list_benchmarks())
    assert "toy-sac" not in list_benchmarks()


def test_benchmark_specs_and_validation(clean_registry):
    bench = _toy_factory()
    assert bench.spec("S1").signals == frozenset({"y"})
    with pytest.raises(UnknownNameError, match="requirement of toy 'S9'; choose one of: S1, bad"):
        bench.spec("S9")
    with pytest.raises(UnknownSignalError, match="'z'"):
        bench.spec("bad")
    broken = dataclasses.replace(bench, spec_texts={"S1": "alw_[0,1](y[t] <= )"})
    with pytest.raises(STLSyntaxError, match="requirement 'S1' of toy"):
        _ = broken.specs
    with pytest.raises(TypeError):
        bench.spec_texts["S2"] = "x"  # read-only
    other = InputSpec.uniform([InputSignal("w", 0, 1)], PiecewiseConstant(2))
    with pytest.raises(ValueError, match=r"covers \(w\) but the system takes \(u\)"):
        dataclasses.replace(bench, inputs=other)
    with pytest.raises(ValueError, match="invalid benchmark id"):
        dataclasses.replace(bench, id="Toy")


# -- demo-tank ----------------------------------------------------------------------------


def _demo_trace(bench, theta):
    return bench.system.simulate(bench.inputs.signals(theta, bench.system.times))


def test_demo_tank_entry():
    bench = make("demo-tank")
    assert "demo-tank" in list_benchmarks()
    assert bench.system.outputs == ("h", "q_pump") and bench.inputs.names[0] == "d_u0"
    assert bench.system.times.size == 201 and bench.inputs.dim == 5
    assert set(bench.specs) == {"S1", "S2"}
    custom = make("demo-tank", inflow_max=2.0, disturbance_max=0.5)
    assert custom.params == dataclasses.replace(TankParams(), inflow_max=2.0, disturbance_max=0.5)
    np.testing.assert_array_equal(custom.inputs.bounds, [[0.0, 0.5]] * 5)
    with pytest.raises(ValueError, match="positive"):
        make("demo-tank", area=-1.0)


def test_demo_tank_physics():
    bench = make("demo-tank", level_max=2.0)
    p = bench.params
    theta = np.array([[0.0] * 5, [1.0] * 5, [0.3] * 5, [1.0, 1.0, 0.0, 0.0, 0.0]])
    tr = _demo_trace(bench, theta)
    h, q = tr["h"], tr["q_pump"]
    # no disturbance: the loop rests at the set-point with the pump matching the outflow
    np.testing.assert_allclose(h[0], p.level_ref, atol=1e-12)
    np.testing.assert_allclose(q[0], p.outflow_coeff * np.sqrt(p.level_ref), atol=1e-12)
    # the strongest disturbance overflows the tank with the pump off
    assert h[1, -1] > p.level_max and np.all(np.diff(h[1]) >= 0) and q[1, -1] == 0.0
    # a small disturbance is rejected by the integral action
    assert abs(h[2, -1] - p.level_ref) < 0.02 and abs(q[2, -1] - 0.2) < 0.02
    # after the disturbance ends the level drains back towards the set-point
    assert h[3].max() > p.level_max and abs(h[3, -1] - p.level_ref) < 0.1
    assert np.all((q >= 0) & (q <= p.inflow_max))


def test_demo_tank_specs():
    bench = make("demo-tank")
    rng = np.random.default_rng(3)
    theta = np.vstack([rng.uniform(0, 1, (200, 5)), rng.integers(0, 2, (56, 5))])
    tr = _demo_trace(bench, theta)
    s1 = robustness(bench.specs["S1"], tr)
    s2 = robustness(bench.specs["S2"], tr)
    assert s1.shape == (256,) and (s1 < 0).any() and (s1 > 0).any()
    np.testing.assert_allclose(s1, bench.params.level_max - tr["h"].max(axis=1))
    assert s2.min() > 0.5  # the level never comes close to empty
