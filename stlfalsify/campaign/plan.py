"""Trial planning: a campaign config expanded to the grid benchmark x solver x trial.

A trial's identity is ``(benchmark, spec, solver, trial index, base seed, budget)``
(:func:`trial_key`); the results store skips a trial whose key it already holds. Trial
``k`` of every cell runs with ``numpy.random.SeedSequence(seed, spawn_key=(k,))``, i.e.
``SeedSequence(seed).spawn(trials)[k]``: the seed depends only on the config, never on
the executor or on the order in which trials finish, and a cell reproduces
``stlfalsify run ID --spec SPEC --solver SOLVER --seed SEED --trials N`` trial by trial.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from typing import Any

from stlfalsify.campaign.config import CampaignConfig, CampaignConfigError, SolverConfig


@dataclass(frozen=True)
class TrialSpec:
    """Everything a worker needs to run one trial (picklable)."""

    benchmark: str
    spec: str
    solver: str
    optimizer: str
    falsified_if: str
    trial: int
    seed: int
    budget: int
    options: Mapping[str, Any] = field(default_factory=dict)
    batch: int | None = None

    @property
    def key(self) -> str:
        """The trial's identity in the results store."""
        return trial_key(self.benchmark, self.spec, self.solver, self.trial, self.seed, self.budget)

    @property
    def settings(self) -> dict[str, Any]:
        """The solver settings outside the key; a stored trial must have the same ones."""
        return {
            "optimizer": self.optimizer,
            "falsified_if": self.falsified_if,
            "options": dict(self.options),
            "batch": self.batch,
        }


def trial_key(benchmark: str, spec: str, solver: str, trial: int, seed: int, budget: int) -> str:
    """The key string of a trial: a JSON array of its identity."""
    return json.dumps([benchmark, spec, solver, int(trial), int(seed), int(budget)])


@dataclass(frozen=True)
class Plan:
    """The trials of a campaign, and the config entries that matched no registered id
    (left out under ``skip_missing``)."""

    trials: tuple[TrialSpec, ...]
    benchmarks: tuple[str, ...]
    missing: tuple[str, ...] = ()


def plan_trials(config: CampaignConfig) -> Plan:
    """Expand ``config`` into trials, ordered benchmark, solver, trial index.

    Raises :class:`CampaignConfigError` when a ``benchmarks`` entry matches no registered
    id (unless ``skip_missing``) or a benchmark lacks the spec a solver is to falsify.
    """
    benchmarks, missing = _expand(config)
    trials = []
    for bid in benchmarks:
        for solver in config.solvers:
            spec, key = resolve_spec(config, solver, bid)
            _check_spec(config, bid, spec, key)
            trials.extend(
                TrialSpec(
                    benchmark=bid,
                    spec=spec,
                    solver=solver.name,
                    optimizer=solver.optimizer,
                    falsified_if=solver.falsified_if,
                    trial=k,
                    seed=config.seed,
                    budget=config.budget,
                    options=solver.options,
                    batch=solver.batch,
                )
                for k in range(config.trials)
            )
    return Plan(tuple(trials), tuple(benchmarks), tuple(missing))


def resolve_spec(config: CampaignConfig, solver: SolverConfig, benchmark: str) -> tuple[str, str]:
    """The spec ``solver`` falsifies on ``benchmark`` and the config key that chose it.

    Precedence: the solver's ``specs`` (first matching glob), the solver's ``spec``, the
    campaign's ``specs`` (first matching glob), the campaign's ``spec``.
    """
    for pattern, spec in solver.specs:
        if fnmatchcase(benchmark, pattern):
            return spec, f"solvers.{solver.name}.specs.{pattern}"
    if solver.spec is not None:
        return solver.spec, f"solvers.{solver.name}.spec"
    for pattern, spec in config.specs:
        if fnmatchcase(benchmark, pattern):
            return spec, f"specs.{pattern}"
    return config.spec, "spec"


def _expand(config: CampaignConfig) -> tuple[list[str], list[str]]:
    from stlfalsify.systems import list_benchmarks

    known = list_benchmarks()
    found: list[str] = []
    missing: list[str] = []
    for i, pattern in enumerate(config.benchmarks):
        matches = [bid for bid in known if fnmatchcase(bid, pattern)]
        if not matches:
            if not config.skip_missing:
                raise CampaignConfigError(
                    f"{_where(config)}: key 'benchmarks[{i}]' = {pattern!r} matches no "
                    f"registered benchmark (set skip_missing = true to run without it); "
                    f"known ids: {', '.join(known)}"
                )
            missing.append(pattern)
        found.extend(bid for bid in matches if bid not in found)
    return found, missing


def _check_spec(config: CampaignConfig, benchmark: str, spec: str, key: str) -> None:
    """A spec name must be one of the benchmark's; a formula text must parse and read only
    signals the system has."""
    from stlfalsify.errors import StlFalsifyError
    from stlfalsify.falsification import _check_signals, _looks_like_name
    from stlfalsify.stl import parse
    from stlfalsify.systems import make

    bench = make(benchmark)
    try:
        if spec in bench.spec_texts:
            bench.spec(spec)
        elif _looks_like_name(spec):
            raise CampaignConfigError(
                f"{benchmark} has no spec {spec!r}; it has: {', '.join(bench.spec_texts)}"
            )
        else:
            _check_signals(parse(spec), bench.system)
    except StlFalsifyError as err:
        raise CampaignConfigError(f"{_where(config)}: key '{key}' = {spec!r}: {err}") from None


def _where(config: CampaignConfig) -> str:
    return str(config.path) if config.path is not None else "config"
