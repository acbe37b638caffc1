"""Breach's CMA-ES (``setup_cmaes`` + Hansen's ``cmaes.m`` 3.55) on top of pycma.

Configuration (reference §3.2, "Port with pycma"):

* initial mean ``x0``: ``"center"`` (default, the box centre), ``"breach"``
  (Breach's rule for UniStep inputs: the nominal value 0 clamped into the
  box, often the lower corner), or an explicit point (clipped into the box);
* initial step ``insigma = (hi - lo) / 3`` per coordinate: ``sigma0 =
  max(insigma)`` and ``CMA_stds = insigma / sigma0``;
* population ``4 + floor(3 ln d)``, pycma's default weights, ``CMA_active``
  off (pycma's default is on, ``cmaes.m``'s off), full covariance;
* bounds by ``cma.BoundPenalty`` (clip for evaluation, adaptive quadratic
  penalty for selection, as ``cmaes.m``), not pycma's default
  ``BoundTransform``;
* ``EvalInitialX``: the first ``ask`` returns ``x0`` alone; its value is not
  used by the update (``cmaes.m`` only logs it);
* stopping: ``tolfun = 1e-12``, ``tolflatfitness = 1``, ``tolx = 1e-11 *
  max(insigma)``, ``tolfunhist = 1e-13``, ``maxiter = 1e3 (d + 5)^2 /
  sqrt(lambda)``, no ``maxfevals`` (the loop owns the budget).

Decisions where pycma and ``cmaes.m`` differ:

* ``cmaes.m`` tests its flat-fitness stops only after the second generation,
  so on a flat landscape Breach stops after ``1 + 3 lambda`` simulations (31
  at ``d = 10``); pycma's ``tolfun`` would fire after the first generation.
  pycma's stop is therefore consulted from the third generation on, which
  reproduces Breach's count;
* pycma's ``BoundPenalty`` raises when its first generation has no fitness
  spread; ``cmaes.m`` starts its fitness-range history at 1. The subclass
  :func:`_pycma`'s ``BreachBoundPenalty`` does the same;
* randomness: an integer seed ``>= 1`` is drawn from the trial generator and
  seeds a private ``numpy.random.Generator`` passed to pycma as ``randn``.
  pycma's own ``seed`` option would reseed numpy's *global* generator, which
  other code in the process can advance between ``ask`` calls;
* no upper limit on the coordinate-wise standard deviations (``cmaes.m`` has none; pycma's
  default ``maxstd_boundrange = 1/3`` caps them at a third of the box width, and its cap
  crashes pycma 4.6 on one-dimensional problems);
* fixed coordinates (``lo == hi``) are removed (``cmaes.m`` would get a zero
  step size); ``d`` in the formulas above counts the free coordinates;
* pycma's other defaults (the ``c_c`` formula, recent default weights) differ
  slightly from 3.55, so runs are statistically, not exactly, equivalent;
* restarts: Breach has none (``Restarts = 0``), and with ``restarts=0``
  :attr:`stopped` becomes true when CMA-ES stops, so a flat landscape ends
  the run early, as in Breach. ``restarts=k`` allows ``k`` IPOP restarts
  from the same ``x0`` and ``sigma0``, the population multiplied by
  ``inc_popsize`` (2, ``cmaes.m``'s ``IncPopSize``) each time, with a fresh
  seed; the initial point is not re-evaluated on a restart.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stlfalsify.optimizers._coroutine import Batches, CoroutineOptimizer
from stlfalsify.optimizers._subspace import Subspace
from stlfalsify.optimizers.base import register_optimizer

#: Generation from which pycma's termination criteria are honoured (``cmaes.m``: ``countiter > 2``).
FIRST_STOP_GENERATION = 3


@functools.cache
def _pycma() -> tuple[ModuleType, type]:
    """pycma and the Breach bound handler, imported on first use: pycma imports
    matplotlib when it is installed, which ``import stlfalsify`` must not."""
    with warnings.catch_warnings():  # pycma warns at import when matplotlib is missing
        warnings.simplefilter("ignore", UserWarning)
        import cma

    class BreachBoundPenalty(cma.BoundPenalty):
        """pycma's ``BoundPenalty`` whose fitness-range history starts at 1, as in
        ``cmaes.m``.

        pycma raises when no generation so far had a positive inter-quartile
        fitness range (a flat landscape); ``cmaes.m`` initialises the history to
        1 and drops that placeholder when the first sensible range arrives.
        """

        def update(self, function_values: list[float], es: cma.CMAEvolutionStrategy) -> object:
            placeholder = not self.hist
            if placeholder:
                self.hist.append(1.0)
            size = len(self.hist)
            result = super().update(function_values, es)
            if placeholder and len(self.hist) > size:
                self.hist.pop()
            return result

    return cma, BreachBoundPenalty


class BreachCMAES(CoroutineOptimizer):
    """CMA-ES configured as Breach configures it, optionally with IPOP restarts.

    Options
    -------
    x0:
        ``"center"`` (default), ``"breach"`` or a point, see the module docstring.
    restarts:
        Number of IPOP restarts after CMA-ES stops (default 0, Breach).
    inc_popsize:
        Population multiplier per restart (default 2).
    popsize:
        Initial population (default ``4 + floor(3 ln d)``).
    """

    name = "cmaes"

    def __init__(
        self,
        bounds: ArrayLike,
        budget: int,
        rng: np.random.Generator,
        x0: str | ArrayLike = "center",
        restarts: int = 0,
        inc_popsize: float = 2,
        popsize: int | None = None,
    ) -> None:
        super().__init__(bounds, budget, rng)
        self._sub = Subspace(self.lower, self.upper)
        self.x0 = self._initial_mean(x0)
        self.restarts = int(restarts)
        self.inc_popsize = float(inc_popsize)
        n = max(self._sub.dim, 1)
        self.popsize = 4 + math.floor(3 * math.log(n)) if popsize is None else int(popsize)
        if self.restarts < 0 or self.popsize < 2 or self.inc_popsize < 1:
            raise ValueError("need restarts >= 0, popsize >= 2 and inc_popsize >= 1")

    def _initial_mean(self, x0: str | ArrayLike) -> NDArray[np.float64]:
        """The initial mean in the free coordinates."""
        sub = self._sub
        if isinstance(x0, str):
            if x0 == "center":
                return (sub.lower + sub.upper) / 2
            if x0 == "breach":
                return np.clip(0.0, sub.lower, sub.upper)
            raise ValueError(f"x0 must be 'center', 'breach' or a point, got {x0!r}")
        point = np.asarray(x0, dtype=np.float64).reshape(-1)
        if point.shape != (self.dim,):
            raise ValueError(f"x0 must have {self.dim} coordinates, got {point.shape}")
        return sub.project(self.clip(point))

    def _run(self) -> Batches:
        sub = self._sub
        yield sub.embed(self.x0)  # EvalInitialX; the value only enters the loop's log
        if sub.dim == 0:
            return
        popsize = self.popsize
        for _ in range(self.restarts + 1):
            es = self._strategy(popsize)
            while not (es.countiter >= FIRST_STOP_GENERATION and es.stop()):
                solutions = es.ask()
                values = yield sub.embed(np.array(solutions))
                es.tell(solutions, values.tolist())
            popsize = int(round(popsize * self.inc_popsize))

    def _strategy(self, popsize: int) -> Any:
        """A ``cma.CMAEvolutionStrategy`` with Breach's options."""
        cma, penalty = _pycma()
        sub = self._sub
        insigma = sub.width / 3
        sigma0 = float(insigma.max())
        n = sub.dim
        options = {
            "bounds": [sub.lower.tolist(), sub.upper.tolist()],
            "BoundaryHandler": penalty,
            "CMA_stds": (insigma / sigma0).tolist(),
            "popsize": popsize,
            "CMA_active": False,
            "tolfun": 1e-12,
            "tolflatfitness": 1,
            "tolx": 1e-11 * sigma0,
            "tolfunhist": 1e-13,
            "maxiter": 1e3 * (n + 5) ** 2 / math.sqrt(popsize),
            "maxfevals": math.inf,
            "maxstd_boundrange": math.inf,
            "randn": _normal_sampler(int(self.rng.integers(1, 2**31 - 1))),
            "seed": math.nan,
            "verbose": -9,
        }
        return cma.CMAEvolutionStrategy(self.x0.tolist(), sigma0, options)


def _normal_sampler(seed: int) -> Callable[..., NDArray[np.float64]]:
    """A ``randn(*shape)`` drawing from a private generator seeded with ``seed``."""
    gen = np.random.default_rng(seed)

    def randn(*shape: int) -> NDArray[np.float64]:
        return gen.standard_normal(shape)

    return randn


register_optimizer(BreachCMAES.name, BreachCMAES)
