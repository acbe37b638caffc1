"""Falsifying-trace plots: the best input of a falsified trial, re-simulated.

The results file keeps only the best input parameters of a trial (small files); the plot
re-simulates them with the registered benchmark and draws each input signal, then, for
every atomic comparison ``lhs op rhs`` of the spec, ``lhs`` over time with ``rhs`` as the
threshold (dashed) and the time window in which the spec reads it shaded (when the
comparison sits under bounded future operators only). The title gives the robustness of
the re-simulation next to the stored one.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from stlfalsify.stl import ast


def predicates(
    formula: ast.Formula, window: tuple[float, float] | None = (0.0, 0.0)
) -> Iterator[tuple[ast.Predicate, tuple[float, float] | None]]:
    """Every predicate of ``formula`` with the absolute time window it is read in (``None``
    when past or binary temporal operators make it more than one window)."""
    if isinstance(formula, ast.Predicate):
        yield formula, window
        return
    if isinstance(formula, (ast.Always, ast.Eventually)) and window is not None:
        iv = formula.interval
        inner: tuple[float, float] | None = (window[0] + iv.lo, window[1] + iv.hi)
    elif isinstance(formula, (ast._Temporal, ast._TemporalBinary)):
        inner = None
    else:
        inner = window
    for child in formula.children:
        yield from predicates(child, inner)


def expression_values(expr: ast.Expr, trace: Any) -> np.ndarray:
    """The value of ``expr`` at every sample of ``trace`` (the monitor evaluates it)."""
    from stlfalsify.stl.monitor import robustness_signal

    return np.asarray(robustness_signal(ast.Predicate(expr, ">=", ast.Const(0.0)), trace))


def resimulate(record: dict[str, Any]) -> tuple[Any, Any, float]:
    """Re-simulate ``record``'s best input: ``(benchmark, trace, robustness)``."""
    from stlfalsify.stl import parse
    from stlfalsify.stl.monitor import robustness
    from stlfalsify.systems import make

    bench = make(record["benchmark"])
    theta = np.asarray(record["best_params"], dtype=np.float64)[None, :]
    system = bench.system
    trace = system.simulate(bench.inputs.on_grid(system.times)(theta)).select(0)
    formula = parse(record["spec_text"])
    return bench, trace, float(robustness(formula, trace))


def plot_trace(record: dict[str, Any], path: str | Path) -> Path:
    """Plot the falsifying trace of the trial ``record`` to the PNG ``path``."""
    from matplotlib.figure import Figure

    from stlfalsify.stl import parse

    bench, trace, rho = resimulate(record)
    formula = parse(record["spec_text"])
    unique = list(dict.fromkeys(predicates(formula)))
    inputs = [s.name for s in bench.system.inputs]
    n = len(inputs) + len(unique)
    fig = Figure(figsize=(8, 1.9 * n + 0.8), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    t = trace.times
    for ax, name in zip(axes[: len(inputs)], inputs, strict=True):
        ax.plot(t, trace[name], color="tab:blue", lw=1.2)
        ax.set_ylabel(name)
        ax.set_title(f"input {name}", fontsize=9, loc="left")
    for ax, (pred, window) in zip(axes[len(inputs) :], unique, strict=True):
        ax.plot(
            t, expression_values(pred.lhs, trace), color="tab:orange", lw=1.2, label=str(pred.lhs)
        )
        if isinstance(pred.rhs, ast.Const):
            ax.axhline(
                pred.rhs.value, color="tab:red", ls="--", lw=1, label=f"threshold {pred.rhs}"
            )
        else:
            ax.plot(t, expression_values(pred.rhs, trace), color="tab:red", ls="--", lw=1,
                    label=str(pred.rhs))  # fmt: skip
        if window is not None:
            hi = min(window[1], float(t[-1])) if math.isfinite(window[1]) else float(t[-1])
            ax.axvspan(window[0], hi, color="0.9", zorder=0, label="read window")
        ax.set_title(str(pred), fontsize=9, loc="left")
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        f"{record['benchmark']} {record['spec']} ({record['solver']}, trial {record['trial']}): "
        f"robustness {float(record['robustness']):.4g} stored, {rho:.4g} re-simulated",
        fontsize=10,
    )
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
