"""Reports: Table 3 cells and best solver, Markdown/CSV/LaTeX, ARCH-COMP CSV, trace plots."""

from __future__ import annotations

import csv
import io
import json

import pytest

from stlfalsify.cli import main
from stlfalsify.report import (
    PAPER,
    ReportError,
    arch_csv,
    comparison_markdown,
    csv_text,
    latex,
    load_trials,
    markdown,
    plot_choices,
    table,
    write_report,
)


def _trial(bench, solver, k, falsified, time, n_sim, spec="S1", error=None, rho=None):
    return {
        "type": "trial",
        "key": json.dumps([bench, spec, solver, k, 0, 300]),
        "benchmark": bench,
        "spec": spec,
        "spec_text": None,
        "solver": solver,
        "trial": k,
        "falsified": falsified,
        "robustness": rho if rho is not None else (-1.0 if falsified else 1.0),
        "n_sim": n_sim,
        "elapsed_s": time,
        "error": error,
        "best_params": None,
    }


#: Known values. acc-t: gnm 2/3 (times 1, 3 -> mean 2; sims 10, 30 -> 20), cmaes 2/3 but
#: faster (0.5, 1.5 -> 1; sims 4, 6 -> 5): cmaes is best. wtk-t: nobody falsifies; sa raised
#: once; sa reads another spec.
RECORDS = [
    _trial("acc-t", "gnm", 0, True, 1.0, 10),
    _trial("acc-t", "gnm", 1, True, 3.0, 30),
    _trial("acc-t", "gnm", 2, False, 9.0, 300),
    _trial("acc-t", "cmaes", 0, True, 0.5, 4),
    _trial("acc-t", "cmaes", 1, True, 1.5, 6),
    _trial("acc-t", "cmaes", 2, False, 9.0, 300),
    _trial("wtk-t", "gnm", 0, False, 2.0, 300),
    _trial("wtk-t", "cmaes", 0, False, 2.0, 300),
    _trial("wtk-t", "sa", 0, False, 0.0, 0, spec="S1-st", error="TypeError: boom"),
]


def test_cells_and_best_solver():
    t = table(RECORDS, ["gnm", "cmaes", "sa"])
    assert t.rows == ("acc-t", "wtk-t") and t.solvers == ("gnm", "cmaes", "sa")
    gnm, cmaes = t.grid["acc-t"]["gnm"], t.grid["acc-t"]["cmaes"]
    assert (gnm.fr, gnm.mean_time_s, gnm.mean_sim, gnm.median_sim) == ("2/3", 2.0, 20.0, 20.0)
    assert (cmaes.fr, cmaes.mean_time_s, cmaes.mean_sim) == ("2/3", 1.0, 5.0)
    assert t.best("acc-t") == {"cmaes"} and t.best("wtk-t") == set()
    assert t.grid["wtk-t"]["sa"].errors == 1
    assert t.spec_label("wtk-t") == "S1 (sa: S1-st)"


def test_markdown_csv_and_latex():
    t = table(RECORDS, ["gnm", "cmaes", "sa"])
    md = markdown(t, "title")
    assert "| `acc-t` | `S1` | 2/3 / 2.00 / 20.0 | **2/3 / 1.00 / 5.0** | - / - / - |" in md
    assert (
        "| `wtk-t` | `S1 (sa: S1-st)` | 0/1 / - / - | 0/1 / - / - | 0/1 / - / - (1 raised) |" in md
    )
    rows = list(csv.DictReader(io.StringIO(csv_text(t))))
    assert rows[0]["cmaes_falsified"] == "2" and rows[0]["cmaes_mean_time_s"] == "1.0"
    assert rows[0]["best"] == "cmaes" and rows[1]["gnm_mean_sim"] == "" and rows[1]["best"] == ""
    tex = latex(t, "Results")
    assert r"\multicolumn{3}{c}{cmaes}" in tex and r"\textbf{2/3} & \textbf{1.00}" in tex
    assert r"\texttt{acc-t} & S1 & 2/3 & 2.00 & 20.0" in tex


def test_arch_comp_rows():
    rows = list(csv.DictReader(io.StringIO(arch_csv(RECORDS, ["gnm", "cmaes", "sa"]))))
    assert [(r["system"], r["solver"]) for r in rows][:2] == [("acc-t", "gnm"), ("acc-t", "cmaes")]
    gnm = rows[0]
    assert gnm["property"] == "S1" and (gnm["falsified_runs"], gnm["runs"]) == ("2", "3")
    assert float(gnm["mean_simulations"]) == 20.0 and float(gnm["median_simulations"]) == 20.0
    assert float(gnm["mean_time_s"]) == 2.0 and gnm["failed_runs"] == "0"
    sa = rows[-1]
    assert (sa["property"], sa["failed_runs"], sa["mean_time_s"]) == ("S1-st", "1", "")


def test_comparison_with_the_paper():
    md = comparison_markdown(table(RECORDS, ["gnm", "cmaes", "sa"]))
    assert "| benchmark | gnm: ours | GNM-BR: paper | cmaes: ours | CMAES-BR: paper |" in md
    # acc-t in Table 3: GNM-BR 3/30 (187.7), CMAES-BR 16/30 (101.5), SA-ST 2/30 (148.0)
    assert "| `acc-t` | 2/3 (20.0) | 3/30 (187.7) | 2/3 (5.0) | 16/30 (101.5) |" in md
    assert "| 0/1 (-) | 30/30 (20.6) |" in md  # wtk-t's SA-ST cell
    assert "demo" not in md
    unknown = [_trial("demo-tank", "gnm", 0, True, 1.0, 3)]
    assert "demo-tank" not in comparison_markdown(table(unknown))  # not in the paper
    assert PAPER["cstr-hr1", "soar"] == (30, 369.0, 61.9)  # Table 4
    assert len(PAPER) == 4 * (32 + 16)  # every cell of Tables 3 and 4


def test_two_specs_in_one_cell_is_an_error():
    clash = [*RECORDS, _trial("acc-t", "gnm", 5, True, 1.0, 10, spec="S2")]
    with pytest.raises(ReportError, match="two specs"):
        table(clash)


def test_plot_choice_is_the_lowest_robustness():
    recs = [
        _trial("a", "gnm", 0, True, 1, 1, rho=-0.5) | {"best_params": [0.0]},
        _trial("a", "sa", 0, True, 1, 1, rho=-2.0) | {"best_params": [0.0]},
        _trial("b", "sa", 0, False, 1, 1) | {"best_params": [0.0]},
    ]
    assert {k: v["solver"] for k, v in plot_choices(recs).items()} == {"a": "sa"}


def test_write_report_from_a_campaign_file(tmp_path, capsys):
    from stlfalsify.campaign import LocalExecutor, execute, parse_config, prepare

    pytest.importorskip("matplotlib")
    config = parse_config(
        {"benchmarks": ["demo-tank"], "trials": 2, "budget": 60, "solvers": ["cmaes", "sa"]}
    )
    campaign = prepare(config, tmp_path)
    execute(campaign, LocalExecutor(1))
    trials, solvers = load_trials(campaign.store.path)
    assert solvers == ["cmaes", "sa"] and len(trials) == 4
    assert main(["report", str(campaign.store.path)]) == 0
    assert "wrote" in capsys.readouterr().out
    names = {p.name for p in tmp_path.iterdir()}
    assert {
        "falsification.md",
        "falsification.csv",
        "falsification.tex",
        "arch.csv",
        "paper_comparison.md",
    } <= names
    if any(r["falsified"] for r in trials):
        assert "trace_demo-tank.png" in names
        assert (tmp_path / "trace_demo-tank.png").stat().st_size > 10_000
    paths = write_report(campaign.store.path, tmp_path / "tables", plots=False)
    assert sorted(p.name for p in paths) == [
        "arch.csv",
        "falsification.csv",
        "falsification.md",
        "falsification.tex",
        "paper_comparison.md",
    ]


def test_report_of_a_missing_file_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "none.jsonl")]) == 2
    assert "no results file" in capsys.readouterr().err
