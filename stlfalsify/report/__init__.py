"""Reports of campaign results (``stlfalsify report``): the paper-style tables in Markdown,
CSV and LaTeX, ARCH-COMP-style CSV rows, and falsifying-trace plots. See
``docs/campaigns.md``."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

from stlfalsify.campaign.store import latest_trials, read_records
from stlfalsify.report.paper import PAPER, comparison_markdown
from stlfalsify.report.tables import (
    ARCH_COLUMNS,
    Cell,
    ReportError,
    Table,
    arch_csv,
    cells,
    csv_text,
    latex,
    markdown,
    table,
)

__all__ = [
    "ARCH_COLUMNS",
    "PAPER",
    "Cell",
    "ReportError",
    "Table",
    "arch_csv",
    "cells",
    "comparison_markdown",
    "csv_text",
    "latex",
    "load_trials",
    "markdown",
    "plot_choices",
    "table",
    "write_report",
]


def load_trials(path: str | Path) -> tuple[list[dict[str, Any]], list[str]]:
    """The trial records of the results file ``path`` (the last record of each key) and
    the solver order of its last header."""
    records = read_records(path)
    trials = list(latest_trials(records).values())
    solvers: list[str] = []
    headers = [r for r in records if r.get("type") == "header"]
    if headers:
        raw = headers[-1].get("config", {}).get("solvers", [])
        solvers = list(raw) if isinstance(raw, (list, dict)) else []
    return trials, solvers


def plot_choices(trials: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per falsified benchmark, the trial whose trace is plotted: the falsified trial of
    the lowest robustness (the first in file order on a tie)."""
    chosen: dict[str, dict[str, Any]] = {}
    for r in trials:
        if not r["falsified"] or r.get("best_params") is None:
            continue
        best = chosen.get(r["benchmark"])
        if best is None or _rho(r) < _rho(best):
            chosen[r["benchmark"]] = r
    return chosen


def _rho(record: dict[str, Any]) -> float:
    value = record["robustness"]
    return math.inf if value is None else float(value)


def write_report(
    results: str | Path, out: str | Path | None = None, *, plots: bool = True
) -> list[Path]:
    """Write ``falsification.md``, ``falsification.csv``, ``falsification.tex``, ``arch.csv``,
    ``paper_comparison.md`` (ours beside the paper's Table 3/4 cells) and, unless
    ``plots`` is false, ``trace_<benchmark>.png`` per falsified benchmark into ``out``
    (default: the folder of ``results``); return the paths written."""
    results = Path(results)
    if not results.is_file():
        raise ReportError(f"no results file {results}")
    out = Path(out) if out is not None else results.parent
    out.mkdir(parents=True, exist_ok=True)
    trials, solvers = load_trials(results)
    if not trials:
        raise ReportError(f"{results} holds no trial records")
    t = table(trials, solvers)
    title = f"Falsification results of `{results}` ({len(trials)} trials)"
    written = []
    for name, text in (
        ("falsification.md", markdown(t, title)),
        ("falsification.csv", csv_text(t)),
        ("falsification.tex", latex(t, f"Falsification results ({len(trials)} trials)")),
        ("arch.csv", arch_csv(trials, t.solvers)),
        ("paper_comparison.md", comparison_markdown(t, f"`{results}` beside the paper")),
    ):
        (out / name).write_text(text, encoding="utf-8")
        written.append(out / name)
    if plots:
        from stlfalsify.errors import StlFalsifyError
        from stlfalsify.report.plots import plot_trace

        for bench, record in plot_choices(trials).items():
            try:
                written.append(plot_trace(record, out / f"trace_{bench}.png"))
            except StlFalsifyError as err:  # e.g. a benchmark not registered here
                warnings.warn(f"no trace plot for {bench}: {err}", stacklevel=2)
    return written
