"""Paper-style tables of a campaign's results (the layout of the paper's Tables 3 and 4).

Rows are benchmarks, column groups solvers; a cell gives ``FR / time / #sim``: falsified
trials / trials, then the mean wall time (s) and the mean number of simulations **over the
falsified trials only**, as the paper does (``-`` when no trial falsified). The best solver
of a row (most falsified trials, then the least mean time) is set in bold. A trial that
raised counts as a trial that did not falsify; the Markdown cell says how many raised.

The ARCH-COMP CSV has one row per benchmark x spec x solver (:data:`ARCH_COLUMNS`).
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from stlfalsify.errors import StlFalsifyError

#: Columns of the ARCH-COMP-style summary CSV: the benchmark id, the spec (name or
#: formula), the solver label, the falsified runs, all runs, the mean and median number of
#: simulations of the falsified runs, their mean wall time in seconds (empty when no run
#: falsified), and the runs that raised instead of finishing.
ARCH_COLUMNS = (
    "system",
    "property",
    "solver",
    "falsified_runs",
    "runs",
    "mean_simulations",
    "median_simulations",
    "mean_time_s",
    "failed_runs",
)


class ReportError(StlFalsifyError, ValueError):
    """Results that cannot be reported (no trials, two specs in one cell)."""


@dataclass(frozen=True)
class Cell:
    """The trials of one benchmark x solver (x spec)."""

    benchmark: str
    solver: str
    spec: str
    runs: int
    falsified: int
    errors: int
    mean_time_s: float
    mean_sim: float
    median_sim: float

    @property
    def fr(self) -> str:
        """``falsified/runs``."""
        return f"{self.falsified}/{self.runs}"


def cells(records: Iterable[dict[str, Any]]) -> list[Cell]:
    """One :class:`Cell` per (benchmark, solver, spec) of the trial ``records``."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["benchmark"], r["solver"], r["spec"]), []).append(r)
    out = []
    for (bench, solver, spec), group in groups.items():
        fals = [r for r in group if r["falsified"]]
        times = [float(r["elapsed_s"]) for r in fals]
        sims = [int(r["n_sim"]) for r in fals]
        out.append(
            Cell(
                benchmark=bench,
                solver=solver,
                spec=spec,
                runs=len(group),
                falsified=len(fals),
                errors=sum(r.get("error") is not None for r in group),
                mean_time_s=statistics.fmean(times) if fals else math.nan,
                mean_sim=statistics.fmean(sims) if fals else math.nan,
                median_sim=float(statistics.median(sims)) if fals else math.nan,
            )
        )
    return out


@dataclass(frozen=True)
class Table:
    """The Table 3 grid: ``rows`` (benchmarks) x ``solvers``, ``grid[b][s]`` a cell."""

    rows: tuple[str, ...]
    solvers: tuple[str, ...]
    grid: dict[str, dict[str, Cell]]

    def best(self, benchmark: str) -> set[str]:
        """The best solvers of a row: most falsified trials, then least mean time (none when
        no solver falsified)."""
        row = self.grid[benchmark]
        ranked = [c for c in row.values() if c.falsified > 0]
        if not ranked:
            return set()
        top = max(c.falsified for c in ranked)
        fastest = min(c.mean_time_s for c in ranked if c.falsified == top)
        return {c.solver for c in ranked if c.falsified == top and c.mean_time_s == fastest}

    def spec_label(self, benchmark: str) -> str:
        """The row's spec, with the solvers that used another one in brackets."""
        row = self.grid[benchmark]
        by_spec: dict[str, list[str]] = {}
        for solver in self.solvers:
            if solver in row:
                by_spec.setdefault(row[solver].spec, []).append(solver)
        main = max(by_spec, key=lambda s: len(by_spec[s]))
        others = [f"{', '.join(v)}: {s}" for s, v in by_spec.items() if s != main]
        return main + (f" ({'; '.join(others)})" if others else "")


def table(records: Sequence[dict[str, Any]], solvers: Sequence[str] | None = None) -> Table:
    """The grid of ``records``; benchmarks sorted by id, solvers in the given order (default:
    first appearance). A benchmark x solver with trials on several specs is an error: give
    the report one spec per cell."""
    grid: dict[str, dict[str, Cell]] = {}
    for c in cells(records):
        row = grid.setdefault(c.benchmark, {})
        if c.solver in row:
            raise ReportError(
                f"{c.benchmark} x {c.solver} has trials on two specs ({row[c.solver].spec!r}, "
                f"{c.spec!r}); report them from separate results files"
            )
        row[c.solver] = c
    seen = list(dict.fromkeys(r["solver"] for r in records))
    order = [s for s in (solvers or []) if s in seen] + [
        s for s in seen if s not in (solvers or [])
    ]
    return Table(tuple(sorted(grid)), tuple(order), grid)


def _number(value: float, digits: int) -> str:
    return "-" if math.isnan(value) else f"{value:.{digits}f}"


def cell_text(cell: Cell | None) -> tuple[str, str, str]:
    """``(FR, mean time, mean #sim)`` as text (``-`` for an empty cell)."""
    if cell is None:
        return ("-", "-", "-")
    return (cell.fr, _number(cell.mean_time_s, 2), _number(cell.mean_sim, 1))


def markdown(t: Table, title: str = "") -> str:
    """The table in Markdown: one column per solver, cells ``FR / time (s) / #sim``."""
    header = ["benchmark", "spec", *(f"{s}: FR / time (s) / #sim" for s in t.solvers)]
    lines = [title, ""] if title else []
    lines += ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for bench in t.rows:
        best = t.best(bench)
        cells_md = []
        for solver in t.solvers:
            cell = t.grid[bench].get(solver)
            text = " / ".join(cell_text(cell))
            if solver in best:
                text = f"**{text}**"
            if cell is not None and cell.errors:
                text += f" ({cell.errors} raised)"
            cells_md.append(text)
        lines.append(f"| `{bench}` | `{t.spec_label(bench)}` | " + " | ".join(cells_md) + " |")
    lines += [
        "",
        "FR: falsified trials / trials; time (s) and #sim: means over the falsified trials. "
        "Bold: the best solver of the row (most falsified, then least time).",
    ]
    return "\n".join(lines) + "\n"


def csv_text(t: Table) -> str:
    """The table as CSV: per solver ``falsified``, ``runs``, ``errors``, ``mean_time_s``,
    ``mean_sim`` (empty when none falsified), and the row's best solvers."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    fields = ("falsified", "runs", "errors", "mean_time_s", "mean_sim")
    writer.writerow(["benchmark", "spec", *(f"{s}_{f}" for s in t.solvers for f in fields), "best"])
    for bench in t.rows:
        row: list[Any] = [bench, t.spec_label(bench)]
        for solver in t.solvers:
            c = t.grid[bench].get(solver)
            if c is None:
                row += [""] * len(fields)
                continue
            row += [
                c.falsified,
                c.runs,
                c.errors,
                _csv_number(c.mean_time_s),
                _csv_number(c.mean_sim),
            ]
        writer.writerow([*row, " ".join(sorted(t.best(bench)))])
    return out.getvalue()


def _csv_number(value: float) -> str:
    return "" if math.isnan(value) else repr(value)


def latex(t: Table, caption: str = "") -> str:
    """The table in LaTeX (booktabs): a ``FR``, ``time``, ``#sim`` column group per solver."""
    cols = "ll" + "rrr" * len(t.solvers)
    groups = " & ".join(rf"\multicolumn{{3}}{{c}}{{{_tex(s)}}}" for s in t.solvers)
    rules = "".join(rf"\cmidrule(lr){{{3 + 3 * i}-{5 + 3 * i}}}" for i in range(len(t.solvers)))
    sub = " & ".join(r"FR & time & \#sim" for _ in t.solvers)
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        *([rf"\caption{{{_tex(caption)}}}"] if caption else []),
        rf"\begin{{tabular}}{{{cols}}}",
        r"\toprule",
        rf" & & {groups} \\",
        rules,
        rf"Benchmark & Spec & {sub} \\",
        r"\midrule",
    ]
    for bench in t.rows:
        best = t.best(bench)
        parts = [rf"\texttt{{{_tex(bench)}}}", _tex(t.spec_label(bench))]
        for solver in t.solvers:
            texts = [_tex(x) for x in cell_text(t.grid[bench].get(solver))]
            if solver in best:
                texts = [rf"\textbf{{{x}}}" for x in texts]
            parts += texts
        lines.append(" & ".join(parts) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


_TEX = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}  # fmt: skip


def _tex(text: str) -> str:
    """``text`` with LaTeX's special characters escaped."""
    return "".join(_TEX.get(ch, ch) for ch in text)


def arch_csv(records: Iterable[dict[str, Any]], solvers: Sequence[str] | None = None) -> str:
    """ARCH-COMP-style summary rows (:data:`ARCH_COLUMNS`), sorted by system, then solver."""
    order = {s: i for i, s in enumerate(solvers or [])}
    rows = sorted(cells(records), key=lambda c: (c.benchmark, order.get(c.solver, len(order)),
                                                 c.solver, c.spec))  # fmt: skip
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(ARCH_COLUMNS)
    for c in rows:
        writer.writerow(
            [c.benchmark, c.spec, c.solver, c.falsified, c.runs, _csv_number(c.mean_sim),
             _csv_number(c.median_sim), _csv_number(c.mean_time_s), c.errors]
        )  # fmt: skip
    return out.getvalue()
