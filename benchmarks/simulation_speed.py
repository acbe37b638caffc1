"""Simulation speed of the benchmark closed loops: traditional (``-t``) and DRL entries.

What it measures
----------------
For every registered benchmark id (entries added later appear by themselves; DRL entries
exist once their trained weights ship), on inputs drawn uniformly from the entry's default
input box, **a new input for every timed simulation** (so ``lr-t`` and ``apv-t``, which plan
per start, pay their planner every time, as in a falsification run):

* **ms / sim, 1 core**: one simulation (batch of 1) through ``System.simulate`` with
  ``numba.set_num_threads(1)``, after a warm-up call (compilation or cache load), median of
  ``--repeat`` runs; and the rate ``1000 / (ms / sim)`` in simulations per second;
* **batch sims/s**: simulations per second for one batch of ``--batch`` (100) simulations on
  one numba thread and on all numba threads (2 on the 2-core reference machine), median of
  ``--batch-repeat`` batches; the ratio "batch / 1-core" divides the all-threads rate by the
  single-core rate;
* **paper s / sim**: Simulink's seconds per simulation in the paper's RQ2 table (Table 3 mean
  time / mean #sim of the successful trials, per tool), where the system's reference card
  gives them, and how many times faster one simulation runs here;
* **vs -t**: a DRL entry's ms / sim divided by its traditional entry's, measured in the same
  run.

Targets (PASS/FAIL, informational: the exit code is 0): the per-entry single-core budgets of
``SINGLE_TARGET_MS``; every batch at least 1.7x the single-core rate; every DRL loop at most
1.5x its traditional loop. The header prints the 1-minute load average: the figures need
otherwise idle cores.

Usage
-----
    python benchmarks/simulation_speed.py                 # every entry
    python benchmarks/simulation_speed.py --ids sc-t wtk-t --repeat 500
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numba
import numpy as np

from stlfalsify.systems import list_benchmarks, make

#: Paper Table 3 (RQ2) per tool: (mean time in s, mean #sim) of the traditional controller.
PAPER_TABLE3 = {
    "acc-t": {
        "GNM-BR": (269.9, 187.7),
        "CMAES-BR": (142.4, 101.5),
        "SA-ST": (148.1, 148.0),
    },
    "cstr-t": {
        "GNM-BR": (292.0, 56.7),
        "CMAES-BR": (190.8, 35.8),
        "SA-ST": (200.29, 47.57),
        "SOAR-ST": (214.0, 50.5),
    },
    "lka-t": {
        "GNM-BR": (636.9, 75.4),
        "CMAES-BR": (414.9, 47.8),
        "SA-ST": (1006.2, 114.8),
        "SOAR-ST": (262.4, 30.8),
    },
    "sc-t": {
        "GNM-BR": (0.3, 1.0),
        "CMAES-BR": (0.3, 1.0),
        "SA-ST": (0.2, 1.0),
        "SOAR-ST": (0.2, 1.0),
    },
    "wtk-t": {
        "GNM-BR": (3.3, 5.8),
        "CMAES-BR": (9.8, 17.6),
        "SA-ST": (8.8, 20.6),
        "SOAR-ST": (4.0, 9.1),
    },
    "wt-t": {
        "GNM-BR": (197.8, 42.9),
        "SA-ST": (335.5, 65.4),
        "SOAR-ST": (255.7, 50.9),
    },
    "afc-t": {
        "SA-ST": (295.2, 148.4),
        "SOAR-ST": (411.3, 157.4),
    },
    "lr-t": {
        "GNM-BR": (4224.7, 80.8),
        "CMAES-BR": (4341.1, 78.4),
        "SA-ST": (6532.2, 92.9),
        "SOAR-ST": (7809.1, 93.2),
    },
}

#: Single-core targets, ms per simulation.
SINGLE_TARGET_MS = {
    "acc-t": 2.0,
    "afc-t": 10.0,
    "apv-t": 10.0,
    "cstr-t": 2.0,
    "lka-t": 1.0,
    "lr-t": 10.0,
    "sc-t": 0.5,
    "wt-t": 20.0,
    "wtk-t": 0.5,
}
#: A DRL closed loop may cost at most this multiple of its traditional loop per simulation.
DRL_TARGET = 1.5
#: The batch on all cores must reach this multiple of the single-core rate.
BATCH_TARGET = 1.7


def median_seconds(calls: list) -> float:
    """Median wall time of the calls (each a zero-argument function), s."""
    times = []
    for fn in calls:
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def fresh_inputs(bench, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` input arrays drawn uniformly from the entry's box (shape ``(n, samples, m)``)."""
    box = bench.inputs.bounds
    theta = rng.uniform(box[:, 0], box[:, 1], (n, bench.inputs.dim))
    return bench.inputs.signals(theta, bench.system.times)


def measure(bench_id: str, batch: int, repeat: int, batch_repeat: int) -> dict[str, float]:
    """Single-core ms per simulation and batch rates (sims/s, 1 thread and all) of one entry.

    Every timed simulation gets a new input, so entries that plan per start (``lr-t``,
    ``apv-t``) pay their planner as a falsification run does (no plan-cache hits)."""
    bench = make(bench_id)
    rng = np.random.default_rng(0)
    sim = bench.system.simulate
    threads = numba.config.NUMBA_NUM_THREADS
    try:
        numba.set_num_threads(1)
        sim(fresh_inputs(bench, 1, rng))  # compile or load from cache
        singles = fresh_inputs(bench, repeat, rng)
        single = median_seconds([lambda i=i: sim(singles[i : i + 1]) for i in range(repeat)])
        batches = [fresh_inputs(bench, batch, rng) for _ in range(batch_repeat)]
        batched_1 = median_seconds([lambda u=u: sim(u) for u in batches])
        numba.set_num_threads(threads)
        sim(fresh_inputs(bench, batch, rng))
        batches = [fresh_inputs(bench, batch, rng) for _ in range(batch_repeat)]
        batched = median_seconds([lambda u=u: sim(u) for u in batches])
    finally:
        numba.set_num_threads(threads)
    return {
        "ms": 1e3 * single,
        "rate": 1.0 / single,
        "batch_rate_1": batch / batched_1,
        "batch_rate": batch / batched,
    }


def paper_seconds(bench_id: str) -> tuple[float, float] | None:
    """Range (min, max) over tools of the paper's seconds per simulation, if known."""
    rows = PAPER_TABLE3.get(bench_id)
    if not rows:
        return None
    per_sim = [t / n for t, n in rows.values()]
    return min(per_sim), max(per_sim)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ids", nargs="*", help="entries to time (default: every *-t id)")
    parser.add_argument("--batch", type=int, default=100, help="simulations per batch (100)")
    parser.add_argument("--repeat", type=int, default=200, help="single-simulation runs (200)")
    parser.add_argument("--batch-repeat", type=int, default=20, help="batch runs (20)")
    args = parser.parse_args(argv)
    ids = args.ids or sorted(
        (i for i in list_benchmarks() if i != "demo-tank"), key=lambda i: (i.split("-")[0], i)
    )
    threads = numba.config.NUMBA_NUM_THREADS
    load = os.getloadavg()[0]
    print(f"numba {numba.__version__}, {threads} threads, batch {args.batch}, load {load:.2f}")
    if load > 0.5:
        print("warning: the machine is busy; the batch figures need idle cores to mean much")
    header = (
        f"{'id':<10} {'ms/sim 1 core':>13} {'sims/s 1 core':>13} {'batch 1 thread':>14} "
        f"{'batch sims/s':>13} "
        f"{'batch/1-core':>12} {'paper s/sim':>13} {'speed-up':>10} {'vs -t':>6}"
    )
    print(header)
    print("-" * len(header))
    verdicts = []
    single_ms: dict[str, float] = {}
    for bench_id in ids:
        r = measure(bench_id, args.batch, args.repeat, args.batch_repeat)
        single_ms[bench_id] = r["ms"]
        traditional = bench_id.split("-")[0] + "-t"
        vs_t = single_ms.get(traditional) if bench_id != traditional else None
        ratio = r["batch_rate"] / r["rate"]
        paper = paper_seconds(bench_id)
        paper_txt = "-" if paper is None else f"{paper[0]:.2f}-{paper[1]:.2f}"
        speedup = "-" if paper is None else f"{paper[0] / (r['ms'] * 1e-3):,.0f}x"
        print(
            f"{bench_id:<10} {r['ms']:>13.3f} {r['rate']:>13,.0f} {r['batch_rate_1']:>14,.0f} "
            f"{r['batch_rate']:>13,.0f} "
            f"{ratio:>12.2f} {paper_txt:>13} {speedup:>10} "
            f"{'-' if vs_t is None else format(r['ms'] / vs_t, '.2f'):>6}"
        )
        if vs_t is not None:
            verdicts.append(
                (
                    f"{bench_id}: <= {DRL_TARGET}x {traditional} per simulation",
                    r["ms"] <= DRL_TARGET * vs_t,
                )
            )
        if bench_id in SINGLE_TARGET_MS:
            target = SINGLE_TARGET_MS[bench_id]
            verdicts.append((f"{bench_id}: <= {target} ms / sim on 1 core", r["ms"] <= target))
        verdicts.append(
            (
                f"{bench_id}: batch of {args.batch} >= {BATCH_TARGET}x the 1-core rate on "
                f"{threads} threads",
                ratio >= BATCH_TARGET,
            )
        )
    print()
    for text, ok in verdicts:
        print(f"{'PASS' if ok else 'FAIL'}  {text}")


if __name__ == "__main__":
    main()
