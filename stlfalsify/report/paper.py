"""The paper's falsification results (its Table 3, RQ2, and Table 4, RQ3), for side-by-side
comparison with a campaign's.

Each entry is ``(FR, mean time (s), mean #sim)`` out of 30 trials with a budget of 300
simulations, the time and #sim averaged over the falsified trials (``None`` when none
falsified), as printed in the paper. Solvers are this package's names: ``gnm`` (GNM-BR),
``cmaes`` (CMAES-BR), ``sa`` (SA-ST), ``soar`` (SOAR-ST). The paper's times are MATLAB /
Simulink wall times on its machine and are not comparable with ours; FR and #sim are.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from stlfalsify.report.tables import Table

#: Trials per cell in the paper.
PAPER_TRIALS = 30

#: The paper's solver names, by this package's.
PAPER_SOLVERS = {"gnm": "GNM-BR", "cmaes": "CMAES-BR", "sa": "SA-ST", "soar": "SOAR-ST"}


class PaperCell(NamedTuple):
    """One cell of the paper: falsified trials of 30, mean time (s) and mean #sim."""

    fr: int
    time_s: float | None
    sim: float | None


def _cells(
    rows: dict[str, list[tuple[int, float | None, float | None]]],
) -> dict[tuple[str, str], PaperCell]:
    """``{benchmark: [gnm, cmaes, sa, soar]}`` -> ``{(benchmark, solver): PaperCell}``."""
    return {
        (bench, solver): PaperCell(*cell)
        for bench, row in rows.items()
        for solver, cell in zip(PAPER_SOLVERS, row, strict=True)
    }


_ = None
#: Table 3 (RQ2), per benchmark the cells of GNM-BR, CMAES-BR, SA-ST, SOAR-ST.
TABLE3: dict[tuple[str, str], PaperCell] = _cells(
    {
        "acc-t": [(3, 269.9, 187.7), (16, 142.4, 101.5), (2, 148.1, 148.0), (0, _, _)],
        "acc-ddpg": [(1, 250.6, 144.0), (0, _, _), (1, 218.6, 147.0), (0, _, _)],
        "acc-td3": [(25, 162.6, 107.9), (16, 76.9, 30.8), (0, _, _), (0, _, _)],
        "acc-sac": [(1, 313.8, 159.0), (9, 263.8, 98.9), (1, 433.7, 272.0), (0, _, _)],
        "cstr-t": [(28, 292.0, 56.7), (30, 190.8, 35.8), (30, 200.29, 47.57), (30, 214.0, 50.5)],
        "cstr-ddpg": [(0, _, _)] * 4,
        "cstr-ppo": [(0, _, _)] * 4,
        "cstr-td3": [(0, _, _)] * 4,
        "afc-t": [(0, _, _), (0, _, _), (9, 295.2, 148.4), (11, 411.3, 157.4)],
        "afc-ddpg": [(0, _, _)] * 4,
        "afc-ppo": [(30, 9.5, 6.8), (10, 37.1, 28.9), (0, _, _), (0, _, _)],
        "afc-a2c": [(30, 9.4, 6.1), (4, 77.3, 61.3), (0, _, _), (0, _, _)],
        "sc-t": [(30, 0.3, 1.0), (30, 0.3, 1.0), (30, 0.2, 1.0), (30, 0.2, 1.0)],
        "sc-ddpg": [(0, _, _)] * 4,
        "sc-ppo": [(0, _, _)] * 4,
        "sc-a2c": [(0, _, _)] * 4,
        "lka-t": [(30, 636.9, 75.4), (27, 414.9, 47.8), (24, 1006.2, 114.8), (30, 262.4, 30.8)],
        "lka-ddpg": [(0, _, _)] * 4,
        "lka-ppo": [(30, 10.6, 10.9), (28, 21.6, 16.6), (29, 28.4, 33.0), (30, 5.2, 7.1)],
        "lka-a2c": [(30, 5.0, 5.0), (30, 9.4, 7.5), (29, 62.8, 64.0), (30, 3.3, 5.2)],
        "lka-sac": [(30, 60.5, 54.0), (28, 82.3, 44.4), (30, 20.7, 25.1), (30, 50.2, 27.6)],
        "apv-t": [(0, _, _)] * 4,
        "apv-ddpg": [(30, 41.5, 1.0), (30, 51.6, 1.0), (30, 112.5, 1.0), (30, 115.9, 1.0)],
        "apv-td3": [(30, 42.8, 1.0), (30, 59.7, 1.0), (30, 119.2, 1.0), (30, 126.2, 1.0)],
        "wt-t": [(30, 197.8, 42.9), (0, _, _), (20, 335.5, 65.4), (30, 255.7, 50.9)],
        "wt-ddpg": [(0, _, _)] * 4,
        "wt-ppo": [(0, _, _)] * 4,
        "wtk-t": [(30, 3.3, 5.8), (30, 9.8, 17.6), (30, 8.8, 20.6), (30, 4.0, 9.1)],
        "wtk-ddpg": [(0, _, _)] * 4,
        "wtk-td3": [(0, _, _)] * 4,
        "lr-t": [(20, 4224.7, 80.8), (16, 4341.1, 78.4), (13, 6532.2, 92.9), (9, 7809.1, 93.2)],
        "lr-ddpg": [(30, 68.5, 1.0), (30, 54.9, 1.0), (30, 78.4, 1.0), (30, 83.7, 1.0)],
    }
)

#: Table 4 (RQ3), the hybrid controllers: HS, HR_0.1, HR_1 and HA are ``-hs``,
#: ``-hr0.1``, ``-hr1`` and ``-ha``.
TABLE4: dict[tuple[str, str], PaperCell] = _cells(
    {
        "acc-hs": [(0, _, _), (11, 177.9, 71.5), (2, 465.4, 188.0), (0, _, _)],
        "acc-hr0.1": [(1, 123.9, 48.0), (0, _, _), (1, 392.1, 183.0), (0, _, _)],
        "acc-hr1": [(3, 313.1, 121.0), (1, 66.2, 26.0), (1, 457.6, 209.0), (0, _, _)],
        "acc-ha": [(4, 437.1, 165.0), (1, 178.9, 72.0), (1, 372.3, 149.0), (0, _, _)],
        "afc-hs": [(0, _, _)] * 4,
        "afc-hr0.1": [(0, _, _)] * 4,
        "afc-hr1": [(29, 148.5, 87.4), (30, 105.1, 61.0), (0, _, _), (0, _, _)],
        "afc-ha": [(0, _, _)] * 4,
        "wtk-hs": [(0, _, _)] * 4,
        "wtk-hr0.1": [(0, _, _)] * 4,
        "wtk-hr1": [(0, _, _)] * 4,
        "wtk-ha": [(0, _, _)] * 4,
        "cstr-hs": [(3, 835.8, 155.0), (1, 1310.6, 292.0), (10, 997.7, 213.4), (11, 973.5, 172.1)],
        "cstr-hr0.1": [(0, _, _)] * 4,
        "cstr-hr1": [(22, 411.2, 87.6), (20, 155.8, 33.2), (18, 578.7, 124.0), (30, 369.0, 61.9)],
        "cstr-ha": [(0, _, _), (0, _, _), (0, _, _), (1, 1940.4, 189.0)],
    }
)
del _

#: Both tables.
PAPER: dict[tuple[str, str], PaperCell] = {**TABLE3, **TABLE4}


def _paper_text(cell: PaperCell) -> str:
    sim = "-" if cell.sim is None else f"{cell.sim:.1f}"
    return f"{cell.fr}/{PAPER_TRIALS} ({sim})"


def comparison_markdown(t: Table, title: str = "") -> str:
    """Markdown: per benchmark of ``t`` that the paper reports and per solver, our ``FR
    (mean #sim)`` beside the paper's; a row the paper does not report is left out."""
    solvers = [s for s in t.solvers if s in PAPER_SOLVERS]
    header = ["benchmark"]
    for s in solvers:
        header += [f"{s}: ours", f"{PAPER_SOLVERS[s]}: paper"]
    lines = [title, ""] if title else []
    lines += ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for bench in t.rows:
        if not any((bench, s) in PAPER for s in solvers):
            continue
        row = [f"`{bench}`"]
        for s in solvers:
            cell = t.grid[bench].get(s)
            sim = "-" if cell is None or math.isnan(cell.mean_sim) else f"{cell.mean_sim:.1f}"
            row.append("-" if cell is None else f"{cell.fr} ({sim})")
            paper = PAPER.get((bench, s))
            row.append("-" if paper is None else _paper_text(paper))
        lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "FR: falsified trials / trials, in brackets the mean #sim of the falsified trials.",
    ]
    return "\n".join(lines) + "\n"
