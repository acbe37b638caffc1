"""The fine-grained RQ1 metrics of the paper (§4.2) on a batch of traces.

Definitions (docs/evaluation.md gives the same text with examples). A trace is sampled on
a grid ``t_0 < ... < t_{n-1}``; every metric reads it only there.

* **Moments of a window** ``I = [a, b]``: the grid samples ``t_k`` with
  ``a - eps_a <= t_k <= b + eps_b`` (``eps = 1e-9 max(1, |bound|)``, the monitor's window
  tolerance). A spec whose top level is a conjunction (disjunction) of windows, such as
  WTK's ``alw_[5,6] ... and alw_[11,12] ...``, has the union of their moments.
* **Holds at a moment**: a formula holds at ``t_k`` iff its robustness there (the monitor's
  :func:`~stlfalsify.stl.robustness_signal`) is ``>= 0``, the satisfaction rule of S1
  (Breach's: ``rho < 0`` is a violation).

The metrics of one run, for the spec patterns of the paper's Table 2:

* **S1** ``alw_I phi1`` and **S5** ``ev_I phi5``: satisfied iff the spec's robustness is
  ``>= 0``. Reported: the satisfaction ratio over the runs.
* **S2** ``alw_I phi2``: the violating moments ``T = {t_k in I : rho_phi2(t_k) < 0}``; the
  absolute error at a moment is the violation depth ``-rho_phi2(t_k)`` (``|error|`` for
  ``|error| == 0``, ``max(|e1|, |e2|)`` for a conjunction of two such equalities,
  ``v_ego - 30`` for ACC's ``v_ego <= 30``). The run's average absolute error is the mean
  over ``T``, its maximum absolute error the maximum over ``T``; both are ``0`` when ``T``
  is empty (the run never violates ``phi2``). Reported: **MAE** and **MAXERR**, the means of
  the two over the runs.
* **S3** ``ev_I alw_I' phi3``: a moment ``t_k in I`` is steady iff ``alw_I' phi3`` holds at
  it (``phi3`` holds on ``[t_k + a', t_k + b']``, the window truncated at the trace end as
  the monitor does); the run's value is ``#steady / #moments of I``. It is positive iff S3
  is satisfied. Reported: the mean over the runs.
* **S4** ``alw_I (phi41 -> ev_I' phi42)``: ``n_v`` is the number of moments of ``I`` at
  which the system is in the fluctuating state, i.e. where the premise is active,
  ``rho_phi41(t_k) > 0`` (``phi41 = not phi3``: exactly where ``phi3`` fails);
  ``n_r`` is the number of those moments at which it reacts, i.e. where
  ``ev_I' phi42`` holds. The run's value is ``n_r / n_v``, and ``1`` when ``n_v = 0``
  (never fluctuating: S4 holds vacuously). S4 is satisfied iff ``n_r = n_v``. Reported:
  the mean over the runs (and how many runs have ``n_v > 0``).

A run whose trace holds a NaN or an infinite value in any signal the metric specs read has
*failed*: it counts as a violation of S1 and S5 (never a pass) and is left out of the
means of MAE, MAXERR, S3 and S4.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stlfalsify.errors import StlFalsifyError
from stlfalsify.stl import Formula, robustness, robustness_signal
from stlfalsify.stl.ast import Always, And, Eventually, Implies, Interval, Or
from stlfalsify.trace import Trace

#: The metric categories of the paper's Table 2, in the order of its columns.
CATEGORIES = ("S1", "S2", "S3", "S4", "S5")

#: The reported metrics (column names of the tables), in order.
METRICS = ("S1", "MAE", "MAXERR", "S3", "S4", "S5")

#: Relative window tolerance, the monitor's (docs/semantics.md, "Windows").
WINDOW_TOL = 1e-9


class PatternError(StlFalsifyError, ValueError):
    """A metric spec that does not follow its category's pattern of the paper's Table 2."""


def moments(times: NDArray[np.float64], interval: Interval) -> NDArray[np.bool_]:
    """Mask ``(n,)`` of the grid samples in the closed window ``interval`` (seconds), with
    the monitor's tolerance ``1e-9 max(1, |bound|)``."""
    t = np.asarray(times, dtype=np.float64)
    lo = interval.lo - WINDOW_TOL * max(1.0, abs(interval.lo))
    hi = interval.hi + WINDOW_TOL * max(1.0, abs(interval.hi))
    return (t >= lo) & (t <= hi)


def _windows(
    formula: Formula, op: type, join: type, category: str
) -> list[tuple[Interval, Formula]]:
    """``[(I, body), ...]`` of ``op_I body``, or of a ``join`` (and/or) of such terms."""
    if isinstance(formula, op):
        return [(formula.interval, formula.arg)]
    if isinstance(formula, join):
        return _windows(formula.left, op, join, category) + _windows(
            formula.right, op, join, category
        )
    name = "alw_I phi" if op is Always else "ev_I psi"
    raise PatternError(f"{category} spec {formula} is not of the pattern {name} (or a union)")


def _over_windows(
    parts: list[tuple[Interval, Formula]], trace: Trace, fill: float, pick
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Robustness ``(B, n)`` of each part's body on its moments, combined with ``pick``
    (min or max) where parts overlap, ``fill`` elsewhere; and the union mask ``(n,)``."""
    times = trace.times
    rho = np.full((trace.batch_size, times.size), fill)
    union = np.zeros(times.size, dtype=bool)
    for interval, body in parts:
        mask = moments(times, interval)
        rho[:, mask] = pick(rho[:, mask], robustness_signal(body, trace)[:, mask])
        union |= mask
    if not union.any():
        raise PatternError(f"the windows {[str(i) for i, _ in parts]} hold no sample of the trace")
    return rho, union


def satisfied(spec: Formula, trace: Trace) -> NDArray[np.bool_]:
    """S1 / S5 per run: robustness ``>= 0``, shape ``(B,)``."""
    return np.asarray(robustness(spec, trace)) >= 0


def violation_errors(
    spec: Formula, trace: Trace
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """S2 per run: (average, maximum) absolute error over the moments where ``phi2`` is
    violated, each ``(B,)``; ``0`` for a run without violation."""
    rho, union = _over_windows(_windows(spec, Always, And, "S2"), trace, np.inf, np.minimum)
    depth = np.where(union & (rho < 0), -rho, 0.0)
    count = (depth > 0).sum(axis=1)
    mean = np.divide(depth.sum(axis=1), count, out=np.zeros(count.shape), where=count > 0)
    return mean, depth.max(axis=1)


def steady_fraction(spec: Formula, trace: Trace) -> NDArray[np.float64]:
    """S3 per run: the fraction of the moments of ``I`` at which ``alw_I' phi3`` holds."""
    rho, union = _over_windows(_windows(spec, Eventually, Or, "S3"), trace, -np.inf, np.maximum)
    return (rho[:, union] >= 0).sum(axis=1) / union.sum()


def recovery_counts(spec: Formula, trace: Trace) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """S4 per run: ``(n_r, n_v)``, each ``(B,)`` (definitions in the module docstring)."""
    parts = _windows(spec, Always, And, "S4")
    times = trace.times
    fluctuating = np.zeros((trace.batch_size, times.size), dtype=bool)
    reacting = np.zeros_like(fluctuating)
    for interval, body in parts:
        if not isinstance(body, Implies):
            raise PatternError(f"S4 spec {spec} is not of the pattern alw_I (phi41 -> psi)")
        mask = moments(times, interval)
        active = robustness_signal(body.left, trace)[:, mask] > 0
        fluctuating[:, mask] |= active
        reacting[:, mask] |= active & (robustness_signal(body.right, trace)[:, mask] >= 0)
    return reacting.sum(axis=1), fluctuating.sum(axis=1)


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of every run of a batch, each ``(B,)``; NaN where the category has no
    spec (and for a failed run, except S1 / S5 which are then ``0``, a violation).

    ``s1``, ``s5``: 1.0 satisfied, 0.0 not; ``mae``, ``maxerr``: S2's average and maximum
    absolute error in the unit of ``phi2``'s robustness; ``s3``: fraction of steady
    moments; ``n_r``, ``n_v``: S4's counts (``s4`` = ``n_r / n_v``, 1 when ``n_v = 0``);
    ``failed``: the trace held a non-finite value where a metric spec reads it.
    """

    s1: NDArray[np.float64]
    mae: NDArray[np.float64]
    maxerr: NDArray[np.float64]
    s3: NDArray[np.float64]
    n_r: NDArray[np.float64]
    n_v: NDArray[np.float64]
    s5: NDArray[np.float64]
    failed: NDArray[np.bool_]

    @property
    def s4(self) -> NDArray[np.float64]:
        """S4's ``n_r / n_v`` per run, 1 where ``n_v = 0``, NaN where undefined."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.n_v == 0, 1.0, self.n_r / self.n_v)


@dataclass(frozen=True)
class Summary:
    """The reported metrics of one controller over ``n`` runs (NaN: no spec for it).

    ``S1``, ``S5``: satisfaction ratios; ``MAE``, ``MAXERR``: means of S2's per-run errors;
    ``S3``: mean steady fraction; ``S4``: mean ``n_r / n_v``; ``s4_defined``: runs with
    ``n_v > 0``; ``failed``: runs with a non-finite trace (violations of S1 and S5, left out
    of the other means).
    """

    n: int
    failed: int
    S1: float
    MAE: float
    MAXERR: float
    S3: float
    S4: float
    s4_defined: int
    S5: float

    def value(self, metric: str) -> float:
        """The metric named ``metric`` (one of :data:`METRICS`)."""
        return float(getattr(self, metric))


def evaluate_runs(trace: Trace, specs: Mapping[str, Formula | None]) -> RunMetrics:
    """All metrics of each run of the batched ``trace``.

    ``specs`` maps the categories ``S1`` ... ``S5`` to the formula playing that role, or
    ``None`` (or no key) where the system defines none.
    """
    batch = trace.batch_size
    if batch is None:
        raise ValueError("evaluate_runs needs a batched trace")
    formulas = {c: specs.get(c) for c in CATEGORIES}
    names = sorted(set().union(*(f.signals for f in formulas.values() if f is not None)))
    failed = np.zeros(batch, dtype=bool)
    for name in names:
        failed |= ~np.isfinite(trace.batched(name)).all(axis=1)
    ok = ~failed
    good = Trace(trace.times, {name: trace.batched(name)[ok] for name in names})

    def per_run(values: NDArray, fail_value: float) -> NDArray[np.float64]:
        out = np.full(batch, fail_value)
        out[ok] = values
        return out

    nan = np.full(batch, np.nan)
    result = {key: nan for key in ("s1", "mae", "maxerr", "s3", "n_r", "n_v", "s5")}
    if not ok.any():
        for key, category in (("s1", "S1"), ("s5", "S5")):
            if formulas[category] is not None:
                result[key] = np.zeros(batch)
        return RunMetrics(**result, failed=failed)
    for key, category in (("s1", "S1"), ("s5", "S5")):
        if formulas[category] is not None:
            result[key] = per_run(satisfied(formulas[category], good), 0.0)
    if formulas["S2"] is not None:
        mae, maxerr = violation_errors(formulas["S2"], good)
        result["mae"], result["maxerr"] = per_run(mae, np.nan), per_run(maxerr, np.nan)
    if formulas["S3"] is not None:
        result["s3"] = per_run(steady_fraction(formulas["S3"], good), np.nan)
    if formulas["S4"] is not None:
        n_r, n_v = recovery_counts(formulas["S4"], good)
        result["n_r"], result["n_v"] = per_run(n_r, np.nan), per_run(n_v, np.nan)
    return RunMetrics(**result, failed=failed)


def summarise(runs: RunMetrics) -> Summary:
    """The reported means over the runs (failed runs are in ``S1`` / ``S5`` as violations
    and outside the other means)."""

    def mean(values: NDArray[np.float64]) -> float:
        finite = values[~np.isnan(values)]
        return float(finite.mean()) if finite.size else float("nan")

    return Summary(
        n=int(runs.failed.size),
        failed=int(runs.failed.sum()),
        S1=mean(runs.s1),
        MAE=mean(runs.mae),
        MAXERR=mean(runs.maxerr),
        S3=mean(runs.s3),
        S4=mean(runs.s4),
        s4_defined=int(np.sum(runs.n_v > 0)),
        S5=mean(runs.s5),
    )
