"""Run an optimiser written as a generator through the ask/tell protocol.

Most search algorithms are easiest to read as a plain loop that evaluates
points and looks at their values. :class:`CoroutineOptimizer` lets a subclass
write exactly that loop as a generator::

    def _run(self):
        while ...:
            y = yield points        # shape (k, d): one natural batch
            ...                     # y: their values, shape (k,)

and turns it into ``ask``/``tell``: ``ask(max_n)`` hands the pending batch
out at most ``max_n`` points at a time (so a CMA-ES population larger than
the budget left is cut without the algorithm knowing), ``tell`` stores the
values and resumes the generator once the whole batch is known. When the
generator returns, the optimiser has stopped.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Generator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stlfalsify.errors import BudgetError
from stlfalsify.optimizers.base import Optimizer

Batches = Generator[NDArray[np.float64], NDArray[np.float64], None]


class CoroutineOptimizer(Optimizer):
    """Base class of the optimisers whose algorithm is the generator :meth:`_run`.

    Termination guard: the falsification loop answers a bit-exact repeat of an
    earlier point from its cache without counting a simulation, so an
    algorithm that only repeats points would never use up the budget. The
    optimiser therefore stops once ``max(100, budget)`` consecutive points it
    handed out were all repeats. :attr:`n_distinct` (the number of distinct
    points handed out, which is the loop's simulation count) lets an algorithm
    budget its phases the way the loop counts; :attr:`n_asked` (every point
    handed out, repeats included) the way a tool that re-simulates repeats does.
    """

    def __init__(self, bounds: ArrayLike, budget: int, rng: np.random.Generator) -> None:
        super().__init__(bounds, budget, rng)
        self._gen: Batches | None = None
        self._done = False
        self._batch = np.empty((0, self.dim))
        self._values = np.empty(0)
        self._given = 0
        self._told = 0
        self._seen: set[bytes] = set()
        self._repeats = 0
        self._asked = 0
        self._patience = max(100, self.budget)

    @abstractmethod
    def _run(self) -> Batches:
        """The algorithm: yield batches of points, receive their values."""

    @property
    def n_asked(self) -> int:
        """Number of points handed out so far, repeats included."""
        return self._asked

    @property
    def n_distinct(self) -> int:
        """Number of distinct points handed out so far."""
        return len(self._seen)

    @property
    def stopped(self) -> bool:
        self._start()
        return self._done

    def ask(self, max_n: int) -> NDArray[np.float64]:
        if int(max_n) < 1:
            raise BudgetError(f"max_n must be at least 1, got {max_n}")
        self._start()
        if self._done:
            raise RuntimeError("ask() called after the optimiser stopped")
        if self._given != self._told:
            raise RuntimeError("ask() called twice without tell()")
        k = min(int(max_n), len(self._batch) - self._given)
        x = self._batch[self._given : self._given + k].copy()
        self._given += k
        self._asked += k
        for row in x:
            key = row.tobytes()
            if key in self._seen:
                self._repeats += 1
            else:
                self._seen.add(key)
                self._repeats = 0
        return x

    def tell(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        y = np.asarray(y, dtype=np.float64).reshape(-1)
        k = self._given - self._told
        if k == 0:
            raise RuntimeError("tell() called without a pending ask()")
        if y.shape != (k,) or np.shape(x) != (k, self.dim):
            raise ValueError(f"tell() expects {k} points and {k} values")
        if np.any(np.isnan(y)):
            raise ValueError("values must not be NaN (use +inf for a failed evaluation)")
        self._values[self._told : self._given] = y
        self._told = self._given
        if self._told == len(self._batch):
            self._advance(self._values.copy())

    def _start(self) -> None:
        if self._gen is None and not self._done:
            self._gen = self._run()
            self._advance(None)

    def _advance(self, values: NDArray[np.float64] | None) -> None:
        assert self._gen is not None
        if self._repeats >= self._patience:
            self._finish()
            return
        try:
            batch = next(self._gen) if values is None else self._gen.send(values)
        except StopIteration:
            self._finish()
            return
        batch = np.array(batch, dtype=np.float64, ndmin=2)
        if batch.ndim != 2 or batch.shape[1] != self.dim or batch.shape[0] == 0:
            raise RuntimeError(f"{type(self).__name__} yielded a batch of shape {batch.shape}")
        self._batch = self.clip(batch)
        self._values = np.empty(len(batch))
        self._given = self._told = 0

    def _finish(self) -> None:
        self._done = True
        if self._gen is not None:
            self._gen.close()
