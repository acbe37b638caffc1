"""RQ1 reports: the metrics table (Markdown and CSV) and the radar chart (PNG, matplotlib).

Radar normalisation (every axis in [0, 1], higher is better, as the paper's Fig. 3): the
ratios S1, S3, S4 and S5 are plotted as they are; MAE and MAXERR as ``1 - x / max_c x_c``
over the controllers ``c`` of the chart (1 for every controller when all are 0). The error
scores are relative: the worst controller scores 0, so a chart of one controller shows 0 on
both; the axis labels carry the raw values. Metrics a system does not define (no spec in
Table 2) have no axis.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from stlfalsify.evaluation.metrics import METRICS
from stlfalsify.evaluation.rq1 import RQ1Result

#: Column headers of the Markdown table, per metric.
HEADERS = {
    "S1": "S1 sat. ratio",
    "MAE": "S2 MAE",
    "MAXERR": "S2 MAXERR",
    "S3": "S3 steady fraction",
    "S4": "S4 mean n_r/n_v",
    "S5": "S5 sat. ratio",
}


def defined_metrics(result: RQ1Result) -> tuple[str, ...]:
    """The metrics whose spec the system defines (S2 gives MAE and MAXERR)."""
    specs = result.setup.specs
    category = {"S1": "S1", "MAE": "S2", "MAXERR": "S2", "S3": "S3", "S4": "S4", "S5": "S5"}
    return tuple(m for m in METRICS if specs[category[m]] is not None)


def _fmt(value: float) -> str:
    return "—" if math.isnan(value) else f"{value:.4g}"


def markdown_table(result: RQ1Result) -> str:
    """The RQ1 table of ``result`` in Markdown: one row per controller, a column per metric
    (``—`` where the system defines none), the runs and failed runs, and the specs used."""
    s = result.setup
    header = ["controller", "runs", "failed", *(HEADERS[m] for m in METRICS)]
    lines = [
        f"RQ1 of `{s.system}`: {len(result.theta)} runs, seed {result.seed}; specs "
        + ", ".join(f"{c} = `{name}`" for c, name in s.specs.items() if name is not None)
        + ".",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    for c in result.controllers:
        m = c.summary
        cells = [f"`{c.id}`", str(m.n), str(m.failed), *(_fmt(m.value(k)) for k in METRICS)]
        if not math.isnan(m.S4):
            cells[3 + METRICS.index("S4")] += f" ({m.s4_defined} runs with n_v > 0)"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_table(result: RQ1Result) -> str:
    """The RQ1 table of ``result`` as CSV (empty cells where a metric is undefined)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["controller", "runs", "failed", *METRICS, "S4_runs_nv_pos", "seed"])
    for c in result.controllers:
        m = c.summary
        values = ["" if math.isnan(m.value(k)) else repr(m.value(k)) for k in METRICS]
        writer.writerow([c.id, m.n, m.failed, *values, m.s4_defined, result.seed])
    return out.getvalue()


def radar_scores(result: RQ1Result) -> dict[str, dict[str, float]]:
    """Controller id -> metric -> normalised score in [0, 1] (higher is better) for the
    defined metrics (module docstring)."""
    metrics = defined_metrics(result)
    scores: dict[str, dict[str, float]] = {c.id: {} for c in result.controllers}
    for m in metrics:
        raw = np.array([c.summary.value(m) for c in result.controllers])
        if m in ("MAE", "MAXERR"):
            top = np.nanmax(raw) if np.isfinite(raw).any() else np.nan
            norm = np.ones_like(raw) if top == 0 else 1.0 - raw / top
        else:
            norm = raw
        for c, v in zip(result.controllers, norm, strict=True):
            scores[c.id][m] = float(v)
    return scores


def radar_chart(result: RQ1Result, path: Path) -> None:
    """Write the radar chart of ``result`` to ``path`` (PNG); needs matplotlib (the
    ``plots`` extra)."""
    try:
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover - matplotlib ships with the dev extra
        raise ImportError(
            f'the radar chart needs matplotlib ({err}); pip install -e ".[plots]"'
        ) from None
    metrics = defined_metrics(result)
    scores = radar_scores(result)
    angles = np.linspace(0.0, 2.0 * np.pi, len(metrics), endpoint=False)
    fig = Figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    for c in result.controllers:
        values = np.nan_to_num([scores[c.id][m] for m in metrics])
        ring = np.append(values, values[0])
        ax.plot(np.append(angles, angles[0]), ring, label=c.id, linewidth=1.5)
        ax.fill(np.append(angles, angles[0]), ring, alpha=0.15)
    labels = []
    for m in metrics:
        raw = ", ".join(_fmt(c.summary.value(m)) for c in result.controllers)
        labels.append(f"{HEADERS[m]}\n({raw})")
    ax.set_xticks(angles)
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([0.25, 0.5, 0.75, 1.0])
    ax.tick_params(axis="y", labelsize=7)
    ax.set_title(
        f"RQ1 {result.setup.system}: {len(result.theta)} runs, seed {result.seed}",
        fontsize=10,
        pad=24,
    )
    ax.legend(loc="lower right", bbox_to_anchor=(1.15, -0.12), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_reports(result: RQ1Result, out: Path) -> list[Path]:
    """Write ``rq1_<system>.md``, ``.csv`` and ``.png`` into the folder ``out`` (created if
    missing); return the three paths."""
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"rq1_{result.setup.system}"
    md, table, png = stem.with_suffix(".md"), stem.with_suffix(".csv"), stem.with_suffix(".png")
    md.write_text(markdown_table(result))
    table.write_text(csv_table(result))
    radar_chart(result, png)
    return [md, table, png]
