"""The RQ1 evaluation: per system, the artifact's random inputs, its evaluation-model settings
and the specs behind the fine-grained metrics; and the loop over controllers.

RQ1 (the paper's §4.2) simulates every controller of a system on the same 100 random inputs
and reports the metrics of :mod:`stlfalsify.evaluation.metrics`. :data:`SETUPS` holds, per
system, what the reference card (``systems/<SYS>.md``, §2 for the inputs, §8 for the
metrics) says about the artifact's RQ1 model:

* ``inputs``: the random input distribution, an :class:`~stlfalsify.signals.InputSpec`
  whose coordinates are drawn i.i.d. uniform in their ranges (``draw="uniform"``), as
  uniform integers (``"integers"``, LR's ``randi``), or not at all (``"nominal"``: APV's
  artifact has no randomness, every run is the nominal start). MATLAB's block RNG streams
  cannot be reproduced; :func:`draw` uses a numpy ``Generator`` seeded by ``seed``.
* ``overrides``: the evaluation model's parameters, passed to
  ``make(f"{system}-{controller}", **overrides)`` for every controller, plus
  ``controller_overrides[controller]`` for that controller only (ACC's DRL entries never
  stop early in the evaluation model: ``terminate=False``).
* ``specs``: the registered spec names playing S1 ... S5 (the paper's Table 2 specs, never
  the RQ1 scripts' variants; ``None`` where Table 2 has none).

docs/evaluation.md tabulates the choices with their card sources.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stlfalsify.errors import StlFalsifyError, UnknownNameError
from stlfalsify.evaluation.metrics import (
    CATEGORIES,
    RunMetrics,
    Summary,
    evaluate_runs,
    summarise,
)
from stlfalsify.signals import (
    BREAKPOINT_TOL,
    Constant,
    InputSignal,
    InputSpec,
    Parameterisation,
    PiecewiseConstant,
)
from stlfalsify.systems import Benchmark, list_benchmarks, make
from stlfalsify.systems.acc import RQ1_SETTINGS as ACC_RQ1_SETTINGS
from stlfalsify.trace import Trace

Draw = Literal["uniform", "integers", "nominal"]


@dataclass(frozen=True)
class SampleHold(Parameterisation):
    """A Simulink *Uniform Random Number* block with sample time ``period`` (s), optionally
    behind a slow-to-fast *Rate Transition* that delays it by ``delay`` s.

    Level ``p_j`` is the block's output from ``t_0 + delay + j period``, held; before
    ``t_0 + delay`` the signal is ``initial`` (the Rate Transition's initial condition);
    the last level is held to the grid end. Unlike :class:`PiecewiseConstant`, a level may
    start at the last grid sample (CSTR's draw at t = 30 s, which only that sample sees).
    A grid point within ``BREAKPOINT_TOL * (t_end - t_0)`` s before a switching time
    belongs to the new level, as in :class:`PiecewiseConstant`.
    """

    period: float
    n_levels: int
    delay: float = 0.0
    initial: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"period must be positive, got {self.period}")
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise ValueError(f"delay must be >= 0, got {self.delay}")
        if isinstance(self.n_levels, bool) or int(self.n_levels) != self.n_levels:
            raise TypeError(f"n_levels must be an int, got {self.n_levels!r}")
        if self.n_levels < 1:
            raise ValueError(f"n_levels must be at least 1, got {self.n_levels}")

    @property
    def n_params(self) -> int:
        return int(self.n_levels)

    def coordinate_names(self, signal: str) -> tuple[str, ...]:
        return tuple(f"{signal}_u{j}" for j in range(self.n_params))

    def _level(self, times: ArrayLike) -> NDArray[np.intp]:
        """Index of the level at each time; ``-1`` before the delay."""
        t = np.asarray(times, dtype=np.float64)
        tol = BREAKPOINT_TOL * (t[-1] - t[0]) / self.period
        j = np.floor((t - t[0] - self.delay) / self.period + tol).astype(np.intp)
        return np.where(j < 0, -1, np.minimum(j, self.n_params - 1))

    def values(self, params: ArrayLike, times: ArrayLike) -> NDArray[np.float64]:
        p = np.array(params, dtype=np.float64, ndmin=2)
        if p.ndim != 2 or p.shape[1] != self.n_params:
            raise ValueError(f"params has shape {np.shape(params)}; expected (B, {self.n_params})")
        j = self._level(times)
        return np.where(j < 0, self.initial, p[:, np.maximum(j, 0)])

    def gather_index(self, times: ArrayLike) -> NDArray[np.intp] | None:
        j = self._level(times)
        return None if (j < 0).any() else j


@dataclass(frozen=True)
class RQ1Setup:
    """How RQ1 evaluates the controllers of one system (see the module docstring).

    ``nominal`` is the search vector of every run when ``draw == "nominal"``; ``card``
    cites the reference card's sections behind the choices.
    """

    system: str
    inputs: InputSpec
    specs: Mapping[str, str | None]
    overrides: Mapping[str, Any] = field(default_factory=dict)
    controller_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    draw: Draw = "uniform"
    nominal: tuple[float, ...] | None = None
    card: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", MappingProxyType(dict(self.overrides)))
        object.__setattr__(
            self,
            "controller_overrides",
            MappingProxyType({c: dict(o) for c, o in self.controller_overrides.items()}),
        )
        specs = {c: self.specs.get(c) for c in CATEGORIES}
        object.__setattr__(self, "specs", MappingProxyType(specs))
        if (self.draw == "nominal") != (self.nominal is not None):
            raise ValueError(f"{self.system}: a nominal vector goes with draw='nominal' only")


def _table2(*names: str) -> dict[str, str]:
    """Categories named as their registered specs (``S1`` plays S1, ...)."""
    return {name: name for name in names}


#: The RQ1 setup of every system with a traditional controller (card sections cited).
SETUPS: Mapping[str, RQ1Setup] = MappingProxyType(
    {
        s.system: s
        for s in (
            RQ1Setup(
                "acc",
                InputSpec([(InputSignal("in_lead", -1.0, 1.0), PiecewiseConstant(15))]),
                _table2("S1", "S2", "S3", "S4", "S5"),
                overrides=ACC_RQ1_SETTINGS,
                # the evaluation model ANDs the RL models' isdone with 0 (card §6.1)
                controller_overrides={a: {"terminate": False} for a in ("ddpg", "td3", "sac")},
                card="ACC §2.3 (a_lead ~ U(-1, 1) every 2 s over T = 30 s, v0_lead = 25), §8",
            ),
            RQ1Setup(
                "afc",
                InputSpec.uniform(
                    (InputSignal("Pedal_Angle", 8.8, 69.0), InputSignal("Engine_Speed", 900, 1100)),
                    PiecewiseConstant(15),
                ),
                _table2("S1", "S2", "S3", "S4"),
                overrides={"pedal_max": 69.0},
                card="AFC §2 (PA ~ U[8.8, 69], ES ~ U[900, 1100], every 2 s: 15 values), §8",
            ),
            RQ1Setup(
                "apv",
                InputSpec.uniform(
                    (InputSignal("xpos", 3.0, 5.0), InputSignal("ypos", 11.0, 13.0)), Constant()
                ),
                _table2("S1", "S2", "S3", "S4", "S5"),
                draw="nominal",
                nominal=(4.0, 12.0),
                card="APV §2.3 (no randomness: egoInitialPose = [4, 12, 0] in every run), §8",
            ),
            RQ1Setup(
                "cstr",
                InputSpec([(InputSignal("dist", 0.0, 0.5), SampleHold(5.0, 7))]),
                _table2("S1", "S2", "S3"),
                card="CSTR §2 (dist ~ U[0, 0.5] at t = 0, 5, ..., 30, held), §8",
            ),
            RQ1Setup(
                "lka",
                InputSpec.uniform(
                    (
                        InputSignal("Vx", 10.0, 30.0),
                        InputSignal("e1_initial", -0.5, 0.5),
                        InputSignal("e2_initial", -0.1, 0.1),
                    ),
                    Constant(),
                ),
                _table2("S1", "S2", "S3", "S4", "S5"),
                overrides={"steering_min": -0.5, "steering_max": 0.5, "vx_max": 30.0},
                card="LKA §2.3 (Vx ~ U(10, 30), e1 ~ U(-0.5, 0.5), e2 ~ U(-0.1, 0.1); "
                "LKA_eval steering +-0.5 rad), §8",
            ),
            RQ1Setup(
                "lr",
                InputSpec([(InputSignal("xpos0", -10.0, 10.0), Constant())]),
                _table2("S1", "S2", "S5"),
                overrides={"xpos0_min": -10.0, "xpos0_max": 10.0},
                draw="integers",
                card="LR §2 (x(0) = randi([-10, 10]), y(0) = 60, re-planned per run), §8",
            ),
            RQ1Setup(
                "sc",
                InputSpec([(InputSignal("Fs", 3.99, 4.01), SampleHold(5.0, 8))]),
                _table2("S1", "S2", "S3"),
                overrides={"input_delay": 5.0},
                card="SC §2 (Fs ~ U[3.99, 4.01] at t = 0, 5, ..., 35; Rate Transition: Fs = 0 "
                "on [0, 5), then 5 s late, the model's input_delay), §8",
            ),
            RQ1Setup(
                "wt",
                InputSpec([(InputSignal("vin", 8.0, 16.0), SampleHold(60.0, 10, 60.0, 12.0))]),
                _table2("S1", "S2", "S3", "S4"),
                card="WT §2 (vin ~ U[8, 16] every 60 s; Rate Transition IC 12 m/s (TE) and "
                "one 60-s sample late), §8",
            ),
            RQ1Setup(
                "wtk",
                InputSpec([(InputSignal("h_ref", 10.0, 20.0), SampleHold(8.0, 4))]),
                _table2("S1", "S2", "S3"),
                card="WTK §2 (h_ref ~ U[10, 20] at t = 0, 8, 16, 24, held), §8",
            ),
        )
    }
)


class UnavailableControllerError(StlFalsifyError, KeyError):
    """A requested controller has no registered benchmark ``<system>-<controller>``."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


def setup(system: str) -> RQ1Setup:
    """The RQ1 setup of ``system`` (``acc``, ``afc``, ...); an unknown name raises
    :class:`~stlfalsify.errors.UnknownNameError` listing the systems."""
    try:
        return SETUPS[system]
    except KeyError:
        raise UnknownNameError("RQ1 system", system, SETUPS) from None


def draw(system: str, n: int = 100, seed: int | np.random.SeedSequence = 0) -> NDArray[np.float64]:
    """The ``(n, d)`` search vectors of RQ1's ``n`` random runs of ``system``, reproducible
    from ``seed`` (``numpy.random.default_rng(seed)``): uniform in each coordinate's range,
    uniform integers for ``draw="integers"``, the nominal vector repeated for ``"nominal"``.
    """
    s = setup(system)
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}")
    box = s.inputs.bounds
    if s.draw == "nominal":
        return np.tile(np.asarray(s.nominal, dtype=np.float64), (int(n), 1))
    rng = np.random.default_rng(seed)
    if s.draw == "integers":
        lo, hi = np.ceil(box[:, 0]), np.floor(box[:, 1])
        return rng.integers(lo, hi, size=(int(n), box.shape[0]), endpoint=True).astype(np.float64)
    return rng.uniform(box[:, 0], box[:, 1], size=(int(n), box.shape[0]))


def controller_ids(system: str, controllers: Sequence[str]) -> list[str]:
    """The benchmark ids ``<system>-<c>``; a controller without a registered entry raises
    :class:`UnavailableControllerError` listing the available ids of ``system``."""
    setup(system)
    registered = set(list_benchmarks())
    available = sorted(b for b in registered if b.startswith(f"{system}-"))
    ids = [f"{system}-{c}" for c in controllers]
    missing = [b for b in ids if b not in registered]
    if missing:
        raise UnavailableControllerError(
            f"no benchmark {', '.join(missing)} (a DRL controller is registered only when its "
            f"trained weights ship); available for {system}: {', '.join(available) or '(none)'}"
        )
    return ids


@dataclass(frozen=True)
class ControllerResult:
    """One controller's RQ1 runs: the benchmark id, per-run metrics and their summary."""

    id: str
    runs: RunMetrics
    summary: Summary


@dataclass(frozen=True)
class RQ1Result:
    """An RQ1 evaluation: the setup, the drawn search vectors ``theta`` ``(n, d)``, the
    seed and the results per controller, in the order requested."""

    setup: RQ1Setup
    theta: NDArray[np.float64]
    seed: int
    controllers: tuple[ControllerResult, ...]


def simulate_runs(bench: Benchmark, inputs: InputSpec, theta: ArrayLike) -> Trace:
    """The batched trace of ``bench`` on the search vectors ``theta`` ``(n, d)`` of
    ``inputs`` (whose signals must be the system's, in order).

    Identical rows are simulated once and their trace repeated (every registered system is
    deterministic): APV's runs are all the nominal start, LR's draw has 21 distinct starts.
    """
    if inputs.input_names != tuple(x.name for x in bench.system.inputs):
        raise ValueError(
            f"{bench.id}: the RQ1 inputs ({', '.join(inputs.input_names)}) are not the "
            "system's inputs"
        )
    rows, inverse = np.unique(np.asarray(theta, dtype=np.float64), axis=0, return_inverse=True)
    times = bench.system.times
    trace = bench.system.simulate(inputs.signals(rows, times))
    index = np.asarray(inverse).reshape(-1)
    return Trace(times, {name: trace.batched(name)[index] for name in trace.names})


def evaluate(
    system: str,
    controllers: Sequence[str] = ("t",),
    n: int = 100,
    seed: int = 0,
    *,
    on_start: Callable[[str], None] | None = None,
) -> RQ1Result:
    """Run RQ1 on ``system`` for each controller (``t``, ``ddpg``, ...) on the same ``n``
    inputs drawn from ``seed``; ``on_start(id)`` is called before each controller's runs
    (a progress hook). Unavailable controllers raise before any simulation."""
    s = setup(system)
    ids = controller_ids(system, controllers)
    theta = draw(system, n, seed)
    results = []
    for bench_id in ids:
        if on_start is not None:
            on_start(bench_id)
        controller = bench_id[len(system) + 1 :]
        bench = make(bench_id, **s.overrides, **s.controller_overrides.get(controller, {}))
        specs = {c: None if name is None else bench.spec(name) for c, name in s.specs.items()}
        runs = evaluate_runs(simulate_runs(bench, s.inputs, theta), specs)
        results.append(ControllerResult(bench_id, runs, summarise(runs)))
    return RQ1Result(s, theta, seed, tuple(results))
