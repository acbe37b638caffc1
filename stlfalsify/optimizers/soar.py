"""SOAR: surrogate-assisted optimisation with crowded EI and local trust regions.

S-TaLiRo's ``SOAR_Taliro_LocalGPs`` (Mathesen, Yaghoubi, Pedrielli, Fainekos,
CASE 2019), reference §3.5. Algorithm::

    X0 = maximin LHS of n0 = 10 d points; evaluate
    Xg, yg = X0, f(X0)            # global GP training set
    A = X0                        # every evaluated point (for crowding)
    while budget left:
        GP = ordinary kriging on (Xg, yg)
        P = Pareto set of (EI_GP(x), CD_A(x)) over the box, both maximised
        x0 = argmax CD over the p in P with EI(p) >= (1 - alpha) max_P EI   # crowded EI
        evaluate x0; Xg += x0; A += x0
        r = min(dist(x0, boundary), min range / 10); TR = [x0 - r, x0 + r]
        while r > min range / 100 and n_sims + n_loc - m < budget and local search on:
            evaluate a maximin LHS of n_loc - m points in TR (not added to Xg)
            GPl = kriging on the local points inside TR
            xk = argmax_TR EI_GPl; evaluate; Xg += xk
            rho = (f0 - fk) / (mu_GPl(x0) - mu_GPl(xk))
            stochastic restart: leave if max|xk - x0| / r < U(0, 1)
            rho < eta0: r *= delta; eta0 < rho < eta1: move to xk;
            otherwise (rho == eta0, rho >= eta1, NaN): move to xk and r *= gamma,
            the new r capped by the distance of the centre to the boundary

Defaults: ``alpha = 0.05``, ``eta0 = 0.25``, ``eta1 = 0.75``, ``delta = 0.75``,
``gamma = 1.25``, crowded EI on, ``n0 = 10 d``, ``n_loc = 5 d``. If ``n0 >= budget``,
``n0 = max(budget - 10, ceil(budget / 2))`` and the local search is off (a pure
crowded-EI Bayesian optimisation), as in SOAR. The surrogate is
:mod:`stlfalsify.optimizers.kriging`.

Quirks of the SOAR code (§3.5.5):

* (a) kept: the trust region is a scalar cube in raw units, so it is very
  narrow in a wide coordinate; ``normalize=True`` runs everything in the unit
  cube instead (trust region, crowding distance, boundary distances);
* (b) kept: a restart point on the boundary gives ``r = 0`` and skips the
  local search (the candidate search clips to the box, as MOPSO does);
* (c) fixed: a restart starts its local set from ``{x0}`` alone; SOAR
  overwrites only the first row of the previous local set, so its first
  local GP of a restart also saw the old trust region's points;
* (d) kept: the global GP learns from the initial design, the restart points
  and the local EI points, not from the local LHS points;
* (e) not applicable: SOAR's ``bestSample`` index bug is in its reporting;
  the falsification loop records the true best point;
* (f) dropped: no ``FinGlobalMod_<run>.mat`` side file.

Inner optimisers (§3.5.6):

* global Pareto search: instead of MOPSO (200 particles x 500 generations,
  about 1e5 GP predictions per restart) a cheaper stand-in: ``2^11``
  scrambled Sobol points plus the previous Pareto set, then three rounds
  of Gaussian perturbations of the current Pareto set (steps 10 %, 3 %, 1 %
  of the range, clipped to the box), keeping the non-dominated set, at most
  200 points (MOPSO's repository size). SOAR's selection rule is then applied
  unchanged;
* local EI maximisation (MATLAB ``particleswarm``): 256 uniform points in the
  trust region, then L-BFGS-B on EI from the two best of them, bounded to the
  trust region, with a batched forward-difference gradient;
* maximin LHS (``lhsdesign(..., 'criterion', 'maximin')``): five scrambled
  ``scipy.stats.qmc.LatinHypercube`` designs, keeping the largest smallest
  pairwise distance (in unit-cube coordinates).

Port decisions: SOAR's budget counts every point it asks for, repeats included,
as S-TaLiRo spends a simulation on a repeat (the falsification loop answers a
bit-exact repeat from its cache, so its simulation count can end below the
budget; counting distinct points instead let SOAR propose the same clipped
boundary point hundreds of times beyond the budget, its GP growing with each
copy, up to minutes per trial); fixed coordinates are removed,
since a zero range would give ``r = 0`` everywhere; a value ``+inf`` enters a
GP as the largest finite value of its training set (0 if none is finite);
S-TaLiRo's ``<= 0`` falsification test is the loop's business.
"""

from __future__ import annotations

import math
from contextlib import AbstractContextManager, nullcontext
from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from scipy.spatial.distance import pdist
from scipy.stats import qmc

from stlfalsify.optimizers._coroutine import Batches, CoroutineOptimizer
from stlfalsify.optimizers._subspace import Subspace
from stlfalsify.optimizers.base import register_optimizer
from stlfalsify.optimizers.kriging import KrigingModel, expected_improvement, fit_kriging

LHS_TRIES = 5
SOBOL_LOG2 = 11
REFINE_STEPS = (0.1, 0.03, 0.01)
REFINE_CHILDREN = 256
MAX_FRONT = 200
LOCAL_CANDIDATES = 256
LOCAL_STARTS = 2
LOCAL_MAX_ITER = 30
FD_STEP = 1e-6


class SOAR(CoroutineOptimizer):
    """SOAR with local GPs (``SOAR_Taliro_LocalGPs``); see the module docstring.

    Options (S-TaLiRo name in brackets)
    -------
    crowding_threshold (crowding_threshold): alpha = 0.05.
    tr_low (TR_lowpass_thresh): eta0 = 0.25.
    tr_high (TR_highpass_thresh): eta1 = 0.75.
    tr_shrink (TR_delta): delta = 0.75.
    tr_grow (TR_gamma): gamma = 1.25.
    crowded_ei (crowded_EI_flag): True; False picks the max-EI Pareto point.
    normalize: False (SOAR's raw units); True works in the unit cube.
    """

    name = "soar"

    def __init__(
        self,
        bounds: ArrayLike,
        budget: int,
        rng: np.random.Generator,
        crowding_threshold: float = 0.05,
        tr_low: float = 0.25,
        tr_high: float = 0.75,
        tr_shrink: float = 0.75,
        tr_grow: float = 1.25,
        crowded_ei: bool = True,
        normalize: bool = False,
    ) -> None:
        super().__init__(bounds, budget, rng)
        self.crowding_threshold = float(crowding_threshold)
        self.tr_low = float(tr_low)
        self.tr_high = float(tr_high)
        self.tr_shrink = float(tr_shrink)
        self.tr_grow = float(tr_grow)
        self.crowded_ei = bool(crowded_ei)
        self.normalize = bool(normalize)
        sub = Subspace(self.lower, self.upper)
        self._sub = sub
        self._lo = np.zeros(sub.dim) if self.normalize else sub.lower
        self._hi = np.ones(sub.dim) if self.normalize else sub.upper

    def tell(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        # The GP fits and searches run while the generator resumes inside tell().
        with _single_threaded_blas():
            super().tell(x, y)

    def _to_box(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Full points from internal (free, possibly normalised) coordinates."""
        sub = self._sub
        return sub.embed(sub.lower + u * sub.width if self.normalize else u)

    def _run(self) -> Batches:
        n = self._sub.dim
        if n == 0:
            yield self._to_box(np.zeros((1, 0)))
            return
        lo, hi, budget = self._lo, self._hi, self.budget
        n0, local_on = 10 * n, True
        if n0 >= budget:
            n0, local_on = max(budget - 10, math.ceil(budget / 2)), False
        x_init = _maximin_lhs(n0, lo, hi, self.rng)
        y_init = yield self._to_box(x_init)
        xg, yg = list(x_init), list(y_init)  # the global GP's training set
        archive = list(x_init)  # every evaluated point, for the crowding distance
        front = np.empty((0, n))
        while self.n_asked < budget:
            model = fit_kriging(np.array(xg), _finite(yg), self.rng)
            x0, front = self._global_point(model, np.array(archive), front)
            f0 = float((yield self._to_box(x0))[0])
            xg.append(x0)
            yg.append(f0)
            archive.append(x0)
            if local_on:
                yield from self._trust_region(x0, f0, xg, yg, archive)

    def _trust_region(
        self,
        x0: NDArray[np.float64],
        f0: float,
        xg: list[NDArray[np.float64]],
        yg: list[float],
        archive: list[NDArray[np.float64]],
    ) -> Batches:
        """The local phase from the restart point ``x0``; appends to ``xg``, ``yg``, ``archive``."""
        lo, hi = self._lo, self._hi
        n_loc = 5 * len(lo)
        min_range = float(np.min(hi - lo))
        r = min(float(np.min(x0 - lo)), float(np.min(hi - x0)), min_range / 10)
        seen_x, seen_y = [x0], [f0]  # this restart's points (quirk (c) fixed)
        local_x, local_y = [x0], [f0]
        while r > 0.01 * min_range and self.n_asked + n_loc - len(local_x) < self.budget:
            if n_loc > len(local_x):
                z = _maximin_lhs(n_loc - len(local_x), x0 - r, x0 + r, self.rng)
                fz = [float(v) for v in (yield self._to_box(z))]
                local_x += list(z)
                local_y += fz
                seen_x += list(z)
                seen_y += fz
                archive += list(z)  # not the global GP's set (quirk (d))
            model = fit_kriging(np.array(local_x), _finite(local_y), self.rng)
            xk = self._local_point(model, x0 - r, x0 + r)
            fk = float((yield self._to_box(xk))[0])
            mu0, muk = model.mean(np.vstack([x0, xk]))
            with np.errstate(divide="ignore", invalid="ignore"):
                rho = np.float64(f0 - fk) / np.float64(mu0 - muk)
            xg.append(xk)
            yg.append(fk)
            archive.append(xk)
            seen_x.append(xk)
            seen_y.append(fk)
            if np.max(np.abs(xk - x0)) / r < self.rng.random():
                return  # stochastic restart: a short step makes leaving likely
            if rho < self.tr_low:
                r *= self.tr_shrink
            else:  # eta0 <= rho, or NaN: move; grow unless eta0 < rho < eta1
                grow = not (self.tr_low < rho < self.tr_high)
                x0, f0 = xk, fk
                edge = min(float(np.min(xk - lo)), float(np.min(hi - xk)))
                r = min(self.tr_grow * r if grow else r, edge)
            inside = [i for i, p in enumerate(seen_x) if np.all(np.abs(p - x0) <= r)]
            local_x = [seen_x[i] for i in inside]
            local_y = [seen_y[i] for i in inside]

    def _global_point(
        self, model: KrigingModel, archive: NDArray[np.float64], front: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """SOAR's restart point from the (EI, CD) Pareto set, and that set."""
        lo, hi = self._lo, self._hi
        columns = np.sort(archive, axis=0)
        sobol = qmc.Sobol(len(lo), scramble=True, rng=self.rng).random_base2(SOBOL_LOG2)
        points = np.vstack([lo + (hi - lo) * sobol, front])
        ei = expected_improvement(model, points)[0]
        cd = _crowding_distance(points, columns)
        keep = _pareto(ei, cd)
        points, ei, cd = points[keep], ei[keep], cd[keep]
        for step in REFINE_STEPS:
            parents = points[self.rng.integers(len(points), size=REFINE_CHILDREN)]
            noise = self.rng.standard_normal(parents.shape) * (step * (hi - lo))
            children = np.clip(parents + noise, lo, hi)
            points = np.vstack([points, children])
            ei = np.concatenate([ei, expected_improvement(model, children)[0]])
            cd = np.concatenate([cd, _crowding_distance(children, columns)])
            keep = _pareto(ei, cd)
            points, ei, cd = points[keep], ei[keep], cd[keep]
        if self.crowded_ei:
            eligible = np.flatnonzero(ei >= (1 - self.crowding_threshold) * ei.max())
            best = eligible[np.argmax(cd[eligible])]
        else:
            best = int(np.argmax(ei))
        return points[best].copy(), points

    def _local_point(
        self, model: KrigingModel, lo: NDArray[np.float64], hi: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Maximise the local GP's EI over the trust region ``[lo, hi]``."""
        candidates = lo + (hi - lo) * self.rng.random((LOCAL_CANDIDATES, len(lo)))
        ei = expected_improvement(model, candidates)[0]
        order = np.argsort(-ei, kind="stable")
        best_x, best_ei = candidates[order[0]], float(ei[order[0]])
        if best_ei <= 0:
            return best_x.copy()
        scale = best_ei
        h = FD_STEP * (hi - lo)
        shifts = np.vstack([np.zeros(len(lo)), np.diag(h)])

        def negative_ei(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
            values = expected_improvement(model, x + shifts)[0] / scale
            return -float(values[0]), -(values[1:] - values[0]) / h

        for start in order[:LOCAL_STARTS]:
            result = minimize(
                negative_ei,
                candidates[start],
                jac=True,
                method="L-BFGS-B",
                bounds=list(zip(lo, hi, strict=True)),
                options={"maxiter": LOCAL_MAX_ITER},
            )
            if -result.fun * scale > best_ei:
                best_x, best_ei = np.clip(result.x, lo, hi), -float(result.fun) * scale
        return best_x.copy()


@cache
def _blas_controller() -> object | None:
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return None
    return ThreadpoolController()


def _single_threaded_blas() -> AbstractContextManager[object]:
    """Limit BLAS to one thread, if ``threadpoolctl`` is installed.

    The GP matrices are small (a few hundred rows), so BLAS threads gain
    little, and on shared or busy cores (parallel trials) they wait for each
    other: a 300-evaluation run at d = 10 cost 80-160 ms per evaluation
    with two OpenBLAS threads on two busy cores, 1 ms with one.
    """
    controller = _blas_controller()
    if controller is None:
        return nullcontext()
    return controller.limit(limits=1, user_api="blas")  # type: ignore[attr-defined]


def _finite(y: list[float]) -> NDArray[np.float64]:
    """Values for a GP: ``+inf`` replaced by the largest finite value (0 if none)."""
    values = np.array(y, dtype=np.float64)
    finite = np.isfinite(values)
    values[~finite] = values[finite].max() if finite.any() else 0.0
    return values


def _maximin_lhs(
    n: int, lo: NDArray[np.float64], hi: NDArray[np.float64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """The best of five random LHS designs by smallest pairwise distance, scaled to ``[lo, hi]``."""
    best, best_score = None, -1.0
    for _ in range(LHS_TRIES):
        u = qmc.LatinHypercube(len(lo), scramble=True, rng=rng).random(n)
        score = float(pdist(u).min()) if n > 1 else 0.0
        if score > best_score:
            best, best_score = u, score
    assert best is not None
    return lo + (hi - lo) * best


def _crowding_distance(
    points: NDArray[np.float64], columns: NDArray[np.float64]
) -> NDArray[np.float64]:
    """SOAR's crowding distance ``sum_h min_a |x_h - a_h|`` of each point.

    ``columns`` is the archive of evaluated points with each column sorted.
    """
    total = np.zeros(len(points))
    last = len(columns) - 1
    for h in range(points.shape[1]):
        col = columns[:, h]
        idx = np.searchsorted(col, points[:, h])
        left = col[np.clip(idx - 1, 0, last)]
        right = col[np.clip(idx, 0, last)]
        total += np.minimum(np.abs(points[:, h] - left), np.abs(points[:, h] - right))
    return total


def _pareto(ei: NDArray[np.float64], cd: NDArray[np.float64]) -> NDArray[np.intp]:
    """Indices of the non-dominated points when both ``ei`` and ``cd`` are maximised (<= 200)."""
    order = np.lexsort((-cd, -ei))
    best_cd = np.maximum.accumulate(cd[order])
    ahead = np.concatenate([[-np.inf], best_cd[:-1]])
    keep = order[cd[order] > ahead]
    if len(keep) > MAX_FRONT:
        keep = keep[np.linspace(0, len(keep) - 1, MAX_FRONT).round().astype(int)]
    return keep


register_optimizer(SOAR.name, SOAR)
