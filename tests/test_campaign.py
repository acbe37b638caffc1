"""Campaigns: config validation, planning and seeds, resume, failing trials, executors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stlfalsify.campaign import (
    CampaignConfigError,
    DaskExecutor,
    LocalExecutor,
    all_records,
    execute,
    load_config,
    parse_config,
    plan_trials,
    prepare,
    read_records,
)
from stlfalsify.campaign.worker import run_trial
from stlfalsify.cli import main

CONFIGS = Path(__file__).resolve().parents[1] / "benchmarks" / "configs"

#: A small grid: two fast entries, two solvers (one S-TaLiRo-style), WTK's spec override.
GRID = {
    "benchmarks": ["demo-tank", "wtk-t"],
    "trials": 2,
    "budget": 30,
    "seed": 3,
    "spec": "S1",
    "specs": {"wtk-t": "S1-rq2"},
    "solvers": {
        "cmaes": {},
        "sa": {"falsified_if": "le0", "specs": {"wtk-*": "S1-rq2-st"}},
    },
}


def _config(**changes):
    return parse_config(GRID | changes, where="test.toml")


def _outcome(record: dict) -> dict:
    """A record without what depends on the machine and the executor (times)."""
    return {k: v for k, v in record.items() if k != "elapsed_s"}


def _by_key(records: list[dict]) -> dict[str, dict]:
    return {r["key"]: _outcome(r) for r in records if r["type"] == "trial"}


# ---------------------------------------------------------------------------- config errors


def _error(data: dict) -> str:
    with pytest.raises(CampaignConfigError) as info:
        plan_trials(parse_config(data, where="bad.toml"))
    return str(info.value)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"trails": 3}, "key 'trails' is not a known key"),
        ({"solvers": {"sa": {"falsifed_if": "le0"}}}, "key 'solvers.sa.falsifed_if'"),
        ({"solvers": {"sa": {"falsified_if": "lte0"}}}, "'solvers.sa.falsified_if' must be"),
        ({"solvers": {"annealing": {}}}, "key 'solvers.annealing' unknown optimiser"),
        ({"solvers": ["cmaes", 3]}, "key 'solvers' must list solver names"),
        ({"trials": 0}, "key 'trials' must be an integer >= 1"),
        ({"budget": "300"}, "key 'budget' must be an integer"),
        ({"benchmarks": []}, "key 'benchmarks' lists no benchmark"),
        ({"benchmarks": ["acc-nope"]}, "'benchmarks[0]' = 'acc-nope' matches no registered"),
        ({"spec": "S9"}, "key 'spec' = 'S9': demo-tank has no spec 'S9'"),
        ({"specs": {"wtk-*": "S7"}}, "key 'specs.wtk-*' = 'S7'"),
        ({"solvers": {"gnm": {"spec": "S1-rq2"}}}, "key 'solvers.gnm.spec' = 'S1-rq2'"),
        ({"spec": "always[0,1] (nope <= 1)"}, "unknown signal 'nope'"),
    ],
)
def test_config_errors_name_the_key(change, expected):
    assert expected in _error(GRID | change)


def test_missing_required_keys_and_unknown_ids_list_the_known_ones():
    assert "key 'trials' is required" in _error({"benchmarks": ["demo-tank"], "solvers": ["sa"]})
    message = _error(GRID | {"benchmarks": ["demo-*", "nope-*"]})
    assert "skip_missing" in message and "known ids: " in message and "demo-tank" in message


def test_load_config_reports_toml_syntax_and_missing_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("trials = = 3\n")
    with pytest.raises(CampaignConfigError, match="bad.toml: not valid TOML"):
        load_config(bad)
    with pytest.raises(CampaignConfigError, match="cannot read campaign config"):
        load_config(tmp_path / "absent.toml")


def test_shipped_configs_load_and_plan():
    rq2 = load_config(CONFIGS / "rq2.toml")
    assert len(rq2.benchmarks) == 32 and rq2.skip_missing
    assert (rq2.trials, rq2.budget, rq2.spec) == (30, 300, "S1-rq2")
    assert {s.name: s.falsified_if for s in rq2.solvers} == {
        "gnm": "lt0", "cmaes": "lt0", "sa": "le0", "soar": "le0",
    }  # fmt: skip
    plan = plan_trials(rq2)
    assert "acc-t" in plan.benchmarks and "wtk-t" in plan.benchmarks
    assert set(plan.benchmarks) | set(plan.missing) == set(rq2.benchmarks)
    wtk = {t.solver: t.spec for t in plan.trials if t.benchmark == "wtk-t"}
    assert wtk == {"gnm": "S1-rq2", "cmaes": "S1-rq2", "sa": "S1-rq2-st", "soar": "S1-rq2-st"}
    rq3_config = load_config(CONFIGS / "rq3.toml")
    rq3 = plan_trials(rq3_config)  # the hybrids that are not registered are skipped
    assert set(rq3.benchmarks) | set(rq3.missing) == set(rq3_config.benchmarks)
    assert "acc-hr0.1" in rq3_config.benchmarks and rq3_config.spec == "S1"
    smoke = plan_trials(load_config(CONFIGS / "smoke.toml"))
    assert len(smoke.trials) == 48 and not smoke.missing


# ---------------------------------------------------------------------------- planning, seeds


def test_plan_resolves_specs_and_seeds_as_stlfalsify_run():
    plan = plan_trials(_config())
    assert len(plan.trials) == 2 * 2 * 2
    specs = {(t.benchmark, t.solver): t.spec for t in plan.trials}
    assert specs == {
        ("demo-tank", "cmaes"): "S1", ("demo-tank", "sa"): "S1",
        ("wtk-t", "cmaes"): "S1-rq2", ("wtk-t", "sa"): "S1-rq2-st",
    }  # fmt: skip
    assert len({t.key for t in plan.trials}) == len(plan.trials)
    # trial k runs with SeedSequence(seed).spawn(trials)[k], as `stlfalsify run` does
    record = run_trial(plan.trials[1])
    assert record["spawn_key"] == [1] and record["seed"] == 3
    from stlfalsify.falsification import falsify

    expected = falsify(
        "demo-tank", "S1", solver="cmaes", budget=30, seed=np.random.SeedSequence(3).spawn(2)[1]
    )
    assert record["n_sim"] == expected.n_simulations
    assert record["best_params"] == expected.best_params.tolist()


# ---------------------------------------------------------------------------- resume, errors


def test_resume_after_a_crash_equals_one_full_run(tmp_path):
    full = prepare(_config(), tmp_path / "full")
    execute(full, LocalExecutor(1))
    reference = _by_key(read_records(full.store.path))

    # a first run of one trial per cell, then a crash in the middle of writing a record
    partial = prepare(_config(trials=1), tmp_path / "resumed")
    first = execute(partial, LocalExecutor(1))
    assert len(first) == 4
    with open(partial.store.path, "a", encoding="utf-8") as f:
        f.write('{"type": "trial", "key": "[\\"demo-tank\\"')  # cut short

    with pytest.warns(UserWarning, match="skipped a line that is not a record"):
        resumed = prepare(_config(), tmp_path / "resumed")
    assert resumed.n_done == 4 and len(resumed.pending) == 4
    second = execute(resumed, LocalExecutor(1))
    assert {r["key"] for r in second}.isdisjoint(r["key"] for r in first)
    records = read_records(resumed.store.path)  # the partial line was cut off
    assert sum(r["type"] == "header" for r in records) == 2
    assert _by_key(records) == reference
    assert len(all_records(resumed, second)) == 8

    again = prepare(_config(), tmp_path / "resumed")
    assert again.pending == () and execute(again, LocalExecutor(1)) == []


def test_a_raising_trial_is_recorded_and_the_campaign_goes_on(tmp_path):
    solvers = {"cmaes": {}, "broken": {"optimizer": "gnm", "options": {"no_such_option": 1}}}
    config = _config(benchmarks=["demo-tank"], solvers=solvers)
    campaign = prepare(config, tmp_path)
    records = execute(campaign, LocalExecutor(1))
    assert len(records) == 4
    broken = [r for r in records if r["solver"] == "broken"]
    assert all("TypeError" in r["error"] and "no_such_option" in r["error"] for r in broken)
    assert all(r["traceback"] and not r["falsified"] for r in broken)
    assert all(r["error"] is None for r in records if r["solver"] == "cmaes")

    assert prepare(config, tmp_path).pending == ()
    retry = prepare(config, tmp_path, retry_errors=True)
    assert sorted(t.solver for t in retry.pending) == ["broken", "broken"]


def test_stored_trials_with_other_solver_settings_are_refused(tmp_path):
    execute(prepare(_config(benchmarks=["demo-tank"]), tmp_path), LocalExecutor(1))
    changed = _config(benchmarks=["demo-tank"], solvers={"cmaes": {}, "sa": {}})
    with pytest.raises(CampaignConfigError, match="use another output folder"):
        prepare(changed, tmp_path)


# ---------------------------------------------------------------------------- executors


def test_local_pool_and_dask_local_cluster_give_the_same_records(tmp_path):
    pytest.importorskip("distributed")
    pool = prepare(_config(), tmp_path / "pool")
    execute(pool, LocalExecutor(2))
    dask = prepare(_config(), tmp_path / "dask")
    execute(dask, DaskExecutor(local_workers=2))
    from_pool = _by_key(read_records(pool.store.path))
    from_dask = _by_key(read_records(dask.store.path))
    assert len(from_pool) == 8 and from_pool == from_dask
    headers = [r for r in read_records(dask.store.path) if r["type"] == "header"]
    assert headers[0]["executor"] == "dask LocalCluster of 2 processes"
    assert headers[0]["config"]["solvers"] == GRID["solvers"] and headers[0]["version"]


# ---------------------------------------------------------------------------- command line


def test_cli_campaign_runs_resumes_and_dry_runs(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text(
        'benchmarks = ["demo-tank", "nope-*"]\nskip_missing = true\ntrials = 2\nbudget = 40\n'
        'solvers = ["cmaes", "gnm"]\n'
    )
    out = tmp_path / "out"
    assert main(["campaign", str(config), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "skipped (skip_missing, not registered): nope-*" in text
    assert "0 already in" in text and "4 to run" in text
    assert "| `demo-tank` | `S1` |" in text
    lines = (out / "results.jsonl").read_text().splitlines()
    assert [json.loads(line)["type"] for line in lines] == ["header"] + ["trial"] * 4

    assert main(["campaign", str(config), "--out", str(out), "--dry-run"]) == 0
    assert "4 already in" in capsys.readouterr().out
    assert main(["campaign", str(config), "--out", str(out), "--quiet"]) == 0
    assert len((out / "results.jsonl").read_text().splitlines()) == 5  # nothing ran again


def test_cli_campaign_config_error_exits_2(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text('benchmarks = ["demo-tank"]\ntrials = 1\nsolvers = ["cmaes"]\nworkers = 2\n')
    assert main(["campaign", str(config)]) == 2
    assert "key 'workers' is not a known key" in capsys.readouterr().err
