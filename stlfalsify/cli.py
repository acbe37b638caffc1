"""The ``stlfalsify`` command line: ``list`` the benchmarks, ``run`` falsification trials,
``train`` a DRL agent (needs the ``train`` extra), ``evaluate`` controllers as the paper's
RQ1 does, run a ``campaign`` from a TOML config and ``report`` its results."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stlfalsify.errors import StlFalsifyError

EXIT_USAGE = 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.handler(args) or 0)
    except StlFalsifyError as err:
        print(f"stlfalsify: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("stlfalsify: interrupted", file=sys.stderr)
        return 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stlfalsify",
        description="Falsify cyber-physical systems against Signal Temporal Logic requirements.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    ls = sub.add_parser("list", help="list the registered benchmarks, their inputs and specs")
    ls.add_argument("pattern", nargs="?", default="*", help="glob over ids (default: all)")
    ls.set_defaults(handler=_cmd_list)

    run = sub.add_parser(
        "run",
        help="run falsification trials on one benchmark",
        description=(
            "Run falsification trials. With --trials N the summary row gives FR (falsified/N), "
            "mean time and mean #simulations over the falsified trials only, as the paper's "
            "Table 3 does, and also the means over all trials."
        ),
    )
    run.add_argument("id", help="benchmark id, e.g. demo-tank (see `stlfalsify list`)")
    run.add_argument("--spec", default="S1", help="spec name (S1...) or an STL formula text")
    run.add_argument("--solver", default="cmaes", help="optimiser name, or ng:<Name>")
    run.add_argument("--budget", type=int, default=300, help="simulations per trial")
    run.add_argument("--seed", type=int, default=0, help="base seed; trials get spawned seeds")
    run.add_argument("--trials", type=int, default=1, help="number of independent trials")
    run.add_argument("--batch", type=int, default=None, help="most simulations per call")
    run.add_argument(
        "--falsified-if", choices=("lt0", "le0"), default="lt0",
        help="violation rule: robustness < 0 (Breach) or <= 0 (S-TaLiRo)",
    )  # fmt: skip
    run.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE",
        help="optimiser option (repeatable), e.g. --option restarts=2",
    )  # fmt: skip
    run.add_argument("--out", type=Path, default=None, help="write every trial to this JSON file")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=_cmd_run)

    tr = sub.add_parser(
        "train",
        help="train a DRL agent with Stable-Baselines3 (needs the train extra)",
        description=(
            "Train the agent <system>-<algo> with its recipe (stlfalsify.rl.recipes), resuming "
            "from OUT/checkpoints when present, then export it to OUT/<id>.npz (+ .json)."
        ),
    )
    tr.add_argument("system", help="system name, e.g. wtk")
    tr.add_argument("--algo", required=True, choices=("ddpg", "td3", "sac", "ppo", "a2c"))
    tr.add_argument("--steps", type=int, default=None, help="total steps (default: the recipe's)")
    tr.add_argument("--seed", type=int, default=0, help="seed of torch, numpy and the env")
    tr.add_argument("--out", type=Path, required=True, help="run folder (checkpoints, logs)")
    tr.add_argument(
        "--checkpoint-every", type=int, default=10_000, help="steps between checkpoints"
    )
    tr.add_argument(
        "--install", action="store_true",
        help="also write the exported agent to the package's weights folder",
    )  # fmt: skip
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(handler=_cmd_train)

    ev = sub.add_parser(
        "evaluate",
        help="RQ1: the fine-grained metrics of a system's controllers on random inputs",
        description=(
            "Simulate the controllers <system>-<c> on the same N random RQ1 inputs of the "
            "system (docs/evaluation.md) and write OUT/rq1_<system>.md, .csv (S1 and S5 "
            "satisfaction ratios, S2 MAE / MAXERR over the violating moments, S3 steady "
            "fraction, S4 mean n_r/n_v) and the radar chart OUT/rq1_<system>.png."
        ),
    )
    ev.add_argument("system", help="system name: acc, afc, apv, cstr, lka, lr, sc, wt, wtk")
    ev.add_argument(
        "--controllers", default="t",
        help="comma-separated controllers, e.g. t,ddpg (benchmark ids <system>-<c>; default t)",
    )  # fmt: skip
    ev.add_argument("--n", type=int, default=100, help="number of random runs")
    ev.add_argument("--seed", type=int, default=0, help="seed of the random inputs")
    ev.add_argument("--out", type=Path, default=Path("."), help="output folder (default: .)")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(handler=_cmd_evaluate)

    ca = sub.add_parser(
        "campaign",
        help="run a falsification campaign from a TOML config (resumable)",
        description=(
            "Run every trial of the config's benchmarks x solvers x trials grid and append "
            "each to OUT/results.jsonl as it ends; running the same command again skips the "
            "finished trials. See docs/campaigns.md."
        ),
    )
    ca.add_argument("config", type=Path, help="campaign config, e.g. benchmarks/configs/rq2.toml")
    ca.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1,
        help="local worker processes (default: the CPU count; 1 runs in this process)",
    )  # fmt: skip
    ca.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help="run on a Dask distributed scheduler, e.g. tcp://host:8786 (dist extra)",
    )  # fmt: skip
    ca.add_argument(
        "--dask-local", type=int, default=None, metavar="N",
        help="run on a Dask LocalCluster of N worker processes (dist extra)",
    )  # fmt: skip
    ca.add_argument("--out", type=Path, default=None, help="output folder (default: the config's)")
    ca.add_argument(
        "--retry-errors", action="store_true", help="run again the stored trials that raised"
    )
    ca.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    ca.add_argument("--quiet", action="store_true", help="no progress bar")
    ca.set_defaults(handler=_cmd_campaign)

    rp = sub.add_parser(
        "report",
        help="tables (Markdown, CSV, LaTeX), ARCH-COMP CSV and trace plots of campaign results",
        description=(
            "Write falsification.md/.csv/.tex (rows benchmarks, a FR / time / #sim group per "
            "solver, best solver in bold), arch.csv and trace_<benchmark>.png (the falsifying "
            "trace, re-simulated) for the results file RESULTS."
        ),
    )
    rp.add_argument("results", type=Path, help="a campaign's results.jsonl")
    rp.add_argument("--out", type=Path, default=None, help="output folder (default: RESULTS's)")
    rp.add_argument("--no-plots", action="store_true", help="tables only")
    rp.set_defaults(handler=_cmd_report)
    return p


# --------------------------------------------------------------------------------------------


def _cmd_list(args: argparse.Namespace) -> int:
    from fnmatch import fnmatch

    from stlfalsify.systems import list_benchmarks, make

    for bid in list_benchmarks():
        if not fnmatch(bid, args.pattern):
            continue
        bench = make(bid)
        inputs = ", ".join(
            f"{s.name} in [{s.lo:g}, {s.hi:g}] ({p.__class__.__name__}"
            + (f" x{p.n_params}" if p.n_params > 1 else "")
            + ")"
            for s, p in bench.inputs.entries
        )
        print(f"{bid}: {bench.description}")
        print(f"  inputs: {inputs}")
        for name, text in bench.spec_texts.items():
            print(f"  {name}: {text}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from stlfalsify.falsification import falsify
    from stlfalsify.optimizers import list_optimizers
    from stlfalsify.systems import make

    bench = make(args.id)
    if args.solver not in list_optimizers() and not args.solver.startswith("ng:"):
        from stlfalsify.errors import UnknownNameError

        raise UnknownNameError("solver", args.solver, [*list_optimizers(), "ng:<Name>"])
    if args.trials < 1:
        raise SystemExit("stlfalsify: error: --trials must be >= 1")
    options = dict(_parse_option(o) for o in args.option)
    seeds = np.random.SeedSequence(args.seed).spawn(args.trials)
    results = []
    with _progress(args.trials, args.quiet) as advance:
        for k, seed in enumerate(seeds):
            res = falsify(
                bench, args.spec, solver=args.solver, budget=args.budget, seed=seed,
                batch=args.batch, falsified_if=args.falsified_if, solver_options=options,
            )  # fmt: skip
            results.append(res)
            print(f"trial {k + 1}/{args.trials}: {res.summary()}", flush=True)
            advance(res.falsified)
    _print_row(bench.id, args.spec, args.solver, results)
    if args.out is not None:
        payload = {"trials": [json.loads(r.to_json()) for r in results]}
        args.out.write_text(json.dumps(payload))
        print(f"wrote {len(results)} trial(s) to {args.out}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    try:
        from stlfalsify.rl.train import train
    except ImportError as err:
        print(
            f"stlfalsify: error: training needs the train extra ({err}); "
            'install it with: pip install -e ".[train]"',
            file=sys.stderr,
        )
        return EXIT_USAGE
    result = train(
        f"{args.system}-{args.algo}",
        out=args.out,
        seed=args.seed,
        steps=args.steps,
        checkpoint_every=args.checkpoint_every,
        install=args.install,
        progress=not args.quiet,
    )
    print(
        f"{args.system}-{args.algo}: {result.steps} steps, {result.episodes} episodes in "
        f"{result.wall_time_s:.0f} s; final mean episode reward {result.final_mean_reward:.1f}; "
        f"exported to {result.agent_path}"
    )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from stlfalsify.evaluation.report import write_reports
    from stlfalsify.evaluation.rq1 import controller_ids, evaluate

    if args.n < 1:
        raise SystemExit("stlfalsify: error: --n must be >= 1")
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not controllers:
        raise SystemExit("stlfalsify: error: --controllers names no controller")
    ids = controller_ids(args.system, controllers)  # fails before any simulation
    with _stage_progress(len(ids), args.quiet) as start:
        result = evaluate(args.system, controllers, n=args.n, seed=args.seed, on_start=start)
    for c in result.controllers:
        m = c.summary
        print(
            f"{c.id}: S1 {m.S1:.3f} | MAE {m.MAE:.4g} | MAXERR {m.MAXERR:.4g} | S3 {m.S3:.3f} "
            f"| S4 {m.S4:.3f} | S5 {m.S5:.3f} ({m.n} runs)".replace("nan", "-")
        )
        if m.failed:
            print(
                f"stlfalsify: {c.id}: {m.failed} of {m.n} simulations failed (non-finite "
                "trace): counted as violations of S1 and S5, left out of the other metrics",
                file=sys.stderr,
            )
    paths = write_reports(result, args.out)
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def _cmd_campaign(args: argparse.Namespace) -> int:
    from stlfalsify.campaign import all_records, execute, load_config, make_executor, prepare
    from stlfalsify.report import markdown, table

    config = load_config(args.config)
    campaign = prepare(config, args.out, retry_errors=args.retry_errors)
    plan = campaign.plan
    print(
        f"campaign {config.name}: {len(plan.benchmarks)} benchmark(s) x {len(config.solvers)} "
        f"solver(s) x {config.trials} trial(s) = {len(plan.trials)} trials, budget "
        f"{config.budget}, seed {config.seed}"
    )
    if plan.missing:
        print(
            f"skipped (skip_missing, not registered): {', '.join(plan.missing)}; running "
            f"with {', '.join(plan.benchmarks) or 'no benchmark'}"
        )
    print(f"{campaign.n_done} already in {campaign.store.path}, {len(campaign.pending)} to run")
    if args.dry_run:
        for trial in campaign.pending:
            print(f"  {trial.benchmark} {trial.spec} {trial.solver} trial {trial.trial}")
        return 0
    executor = make_executor(args.workers, args.scheduler, args.dask_local)
    if campaign.pending:
        print(f"running on {executor.description}", flush=True)
    with _progress(len(campaign.pending), args.quiet) as advance:

        def on_record(record: dict[str, Any]) -> None:
            if record["error"] is not None:
                print(
                    f"{record['benchmark']} {record['spec']} {record['solver']} trial "
                    f"{record['trial']} raised {record['error']}",
                    file=sys.stderr,
                )
            advance(record["falsified"])

        new = execute(campaign, executor, on_record)
    records = all_records(campaign, new)
    if records:
        print(markdown(table(records, [s.name for s in config.solvers])), end="")
    path = campaign.store.path
    print(f"results in {path}; tables and plots: stlfalsify report {path}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from stlfalsify.report import write_report

    paths = write_report(args.results, args.out, plots=not args.no_plots)
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def _parse_option(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise SystemExit(f"stlfalsify: error: --option expects KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def _print_row(bid: str, spec: str, solver: str, results: list) -> None:
    n = len(results)
    fals = [r for r in results if r.falsified]

    def mean(values: list[float]) -> str:
        return f"{np.mean(values):.3f}" if values else "-"

    print(
        f"{bid} {spec} {solver}: FR {len(fals)}/{n} | falsified trials: mean time "
        f"{mean([r.elapsed_s for r in fals])} s, mean #sim {mean([r.n_simulations for r in fals])}"
        f" | all trials: mean time {mean([r.elapsed_s for r in results])} s, mean #sim "
        f"{mean([r.n_simulations for r in results])}"
    )


class _progress:
    """A rich progress bar over trials on stderr (a no-op when quiet or not a terminal)."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total = total
        self.enabled = not quiet and total > 1
        self.falsified = 0
        self._bar: Any = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            self._bar = Progress(
                "[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                TimeRemainingColumn(), console=Console(stderr=True), transient=True,
            )  # fmt: skip
            self._bar.start()
            self._task = self._bar.add_task("trials (0 falsified)", total=self.total)
        return self._advance

    def _advance(self, falsified: bool) -> None:
        self.falsified += bool(falsified)
        if self._bar is not None:
            self._bar.update(
                self._task, advance=1, description=f"trials ({self.falsified} falsified)"
            )

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()


class _stage_progress:
    """A rich progress bar over named stages (controllers) on stderr; a no-op when quiet."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total = total
        self.enabled = not quiet
        self._bar: Any = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

            self._bar = Progress(
                "[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                TimeElapsedColumn(), console=Console(stderr=True), transient=True,
            )  # fmt: skip
            self._bar.start()
            self._task = self._bar.add_task("starting", total=self.total)
            self._started = 0
        return self._start

    def _start(self, name: str) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=self._started, description=name)
            self._started += 1

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=self._started)
            self._bar.stop()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
