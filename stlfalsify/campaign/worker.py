"""What a worker process runs: one trial, turned into a JSON-ready record.

Each process builds a benchmark once (:func:`benchmark`, cached per process), so a
numba-compiled system loads its kernels once per worker, not once per trial. With
``single_thread`` the trial runs numba and the BLAS libraries on one thread, so that
several workers on one machine do not oversubscribe its cores.
"""

from __future__ import annotations

import math
import signal
import time
import traceback
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

import stlfalsify
from stlfalsify.campaign.plan import TrialSpec

if TYPE_CHECKING:
    from stlfalsify.systems import Benchmark


@cache
def benchmark(bid: str) -> Benchmark:
    """``make(bid)``, built once per process."""
    from stlfalsify.systems import make

    return make(bid)


def ignore_interrupts() -> None:
    """Pool initializer: Ctrl-C reaches the parent, which ends the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_trial(trial: TrialSpec, single_thread: bool = False) -> dict[str, Any]:
    """Run ``trial`` and return its record; an exception becomes the record's ``error``."""
    from threadpoolctl import threadpool_limits

    from stlfalsify.falsification import falsify

    record = base_record(trial)
    start = time.perf_counter()
    try:
        if single_thread:
            import numba

            numba.set_num_threads(1)
        with threadpool_limits(1 if single_thread else None):
            result = falsify(
                benchmark(trial.benchmark),
                trial.spec,
                solver=trial.optimizer,
                budget=trial.budget,
                seed=np.random.SeedSequence(trial.seed, spawn_key=(trial.trial,)),
                batch=trial.batch,
                falsified_if=trial.falsified_if,  # type: ignore[arg-type]
                solver_options=dict(trial.options),
            )
    except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
        record.update(
            elapsed_s=time.perf_counter() - start,
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(),
        )
        return record
    record.update(
        spec_text=result.spec,
        falsified=bool(result.falsified),
        robustness=_number(result.best_robustness),
        n_sim=int(result.n_simulations),
        n_failed=int(result.n_failed),
        elapsed_s=float(result.elapsed_s),
        stop_reason=result.stop_reason,
        best_params=[float(v) for v in result.best_params],
        best_param_names=list(result.best_param_names),
    )
    return record


def base_record(trial: TrialSpec) -> dict[str, Any]:
    """The record of ``trial`` before it runs (the fields of a trial that raised)."""
    return {
        "type": "trial",
        "key": trial.key,
        "benchmark": trial.benchmark,
        "spec": trial.spec,
        "spec_text": None,
        "solver": trial.solver,
        "settings": trial.settings,
        "trial": trial.trial,
        "seed": trial.seed,
        "spawn_key": [trial.trial],
        "budget": trial.budget,
        "falsified": False,
        "robustness": None,
        "n_sim": 0,
        "n_failed": 0,
        "elapsed_s": 0.0,
        "stop_reason": None,
        "error": None,
        "traceback": None,
        "best_params": None,
        "best_param_names": None,
        "version": stlfalsify.__version__,
    }


def _number(value: float) -> float | str:
    """A float for JSON: finite as is, infinities as the strings ``"inf"``/``"-inf"``."""
    if math.isfinite(value):
        return float(value)
    return "-inf" if value < 0 else "inf"
