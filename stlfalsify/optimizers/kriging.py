"""Ordinary kriging as SOAR fits it (``OK_Rmodel_kd_nugget`` / ``OK_Rpredict``).

Model (reference §3.5.1), training data ``X`` (k, d), ``y`` (k,):

1. inputs scaled by the training data's own per-coordinate min and max;
2. Gaussian ARD correlation ``R_ij = exp(-sum_h theta_h (x_ih - x_jh)^2)``
   and a constant mean ``beta`` estimated by generalised least squares;
3. ``theta0_h = ln 2 / d * mean(|x_ih - x_jh|)^-2`` over all ``k^2`` ordered
   pairs (the zero diagonal included);
4. nugget fixed from ``R0 = R(theta0)``: ``delta = max(0, lmax (kappa - e^13) /
   (kappa (e^13 - 1)))`` with ``kappa = cond_2(R0)``, which caps the condition
   number near ``e^13``; ``C = R + delta I``;
5. ``theta`` minimises the concentrated likelihood ``k ln sigma2 + ln det C``,
   ``theta_h >= 1e-3``. MATLAB runs ``fmincon`` from ``theta0``; here
   L-BFGS-B runs on ``log theta`` with the analytic gradient, at most 500
   iterations. A non-positive-definite ``C`` (a ``LinAlgError`` in the
   Cholesky factorisation) restarts the fit, as SOAR does, from
   ``theta ~ U(0, 1)^d`` with ``theta_h >= 1e-4``;
6. prediction ``mu = beta + r' C^-1 (y - beta)`` and ``s2 = sigma2 (1 - r' C^-1 r
   + (1 - 1' C^-1 r)^2 / 1' C^-1 1)``, the last term accounting for the
   estimated mean.

Port decisions: a constant input column (zero range) is scaled by 1 instead of
dividing by zero, and its ``theta0`` uses a mean distance of 1; ``s2`` is
clipped at 0 (MATLAB would take a complex square root); when the second fit
fails too (SOAR aborts the run) the best ``theta`` met so far is kept (``theta0``
always factorises thanks to the nugget); constant ``y`` skips the likelihood
fit (``sigma2 = 0``, the likelihood is unbounded) and predicts that constant
with zero variance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import LinAlgError, cho_solve, solve_triangular
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs
from scipy.optimize import minimize
from scipy.spatial.distance import cdist
from scipy.stats import norm

#: ``log(cond)`` at which the nugget starts to act.
LOG_COND_CAP = 13.0
THETA_MIN, THETA_MIN_RETRY = 1e-3, 1e-4
MAX_ITER = 500


@dataclass(frozen=True)
class KrigingModel:
    """A fitted ordinary-kriging model; see the module docstring for the formulas."""

    x_points: NDArray[np.float64]
    """Training inputs as given, shape (k, d)."""
    x_min: NDArray[np.float64]
    x_scale: NDArray[np.float64]
    x_train: NDArray[np.float64]
    """Scaled training inputs, shape (k, d)."""
    y_train: NDArray[np.float64]
    theta: NDArray[np.float64]
    nugget: float
    beta: float
    sigma2: float
    chol: NDArray[np.float64]
    """Lower Cholesky factor of ``C``."""
    alpha: NDArray[np.float64]
    """``C^-1 (y - beta)``."""
    c_inv_one: NDArray[np.float64]
    one_c_inv_one: float

    def predict(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and variance (clipped at 0) at the points ``x`` (shape (m, d)), each shape (m,)."""
        r = self._correlation(x)
        mu = self.beta + r @ self.alpha
        v = solve_triangular(self.chol, r.T, lower=True, check_finite=False)
        gap = 1 - r @ self.c_inv_one
        s2 = self.sigma2 * (1 - np.sum(v * v, axis=0) + gap * gap / self.one_c_inv_one)
        return mu, np.maximum(s2, 0.0)

    def mean(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Predicted mean only, shape (m,)."""
        return self.beta + self._correlation(x) @ self.alpha

    def _correlation(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        root = np.sqrt(self.theta)
        z = (np.atleast_2d(x) - self.x_min) / self.x_scale
        return np.exp(-cdist(z * root, self.x_train * root, "sqeuclidean"))


@dataclass(frozen=True)
class _Pairs:
    """The squared scaled distances of the ``k (k - 1) / 2`` pairs ``i > j``, per coordinate.

    ``R`` is symmetric with a unit diagonal, so the likelihood needs only these pairs: half
    the work of the full ``(k, k, d)`` array, and no ``k x k`` identity solves.
    """

    k: int
    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    sq: NDArray[np.float64]
    """Shape (k (k - 1) / 2, d)."""

    def correlation(
        self, theta: NDArray[np.float64], nugget: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``C = R(theta) + nugget I`` with only its lower triangle filled (LAPACK reads no
        more), and ``R`` on the pairs."""
        r = np.exp(-(self.sq @ theta))
        c = np.zeros((self.k, self.k))
        c[self.rows, self.cols] = r
        c.flat[:: self.k + 1] = 1.0 + nugget
        return c, r


def _pairs(z: NDArray[np.float64]) -> _Pairs:
    k = len(z)
    rows, cols = np.tril_indices(k, -1)
    diff = z[rows] - z[cols]
    return _Pairs(k, rows, cols, diff * diff)


def fit_kriging(
    x: NDArray[np.float64], y: NDArray[np.float64], rng: np.random.Generator
) -> KrigingModel:
    """Fit ordinary kriging to ``x`` (k, d) and finite ``y`` (k,); ``rng`` serves the retry."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    k, d = x.shape
    x_min = x.min(axis=0)
    x_scale = x.max(axis=0) - x_min
    x_scale[x_scale == 0] = 1.0
    z = (x - x_min) / x_scale
    pairs = _pairs(z)
    # mean |x_ih - x_jh| over all k^2 ordered pairs, the zero diagonal included
    mean_abs = 2.0 * np.sqrt(pairs.sq).sum(axis=0) / k**2
    mean_abs[mean_abs == 0] = 1.0
    theta0 = np.log(2) / d / mean_abs**2
    nugget = _nugget(pairs.correlation(theta0, 0.0)[0])
    theta = theta0 if np.ptp(y) == 0 else _fit_theta(pairs, y, nugget, theta0, rng)
    return _model(x, x_min, x_scale, z, y, theta, nugget, pairs)


def expected_improvement(
    model: KrigingModel, x: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """SOAR's EI (incumbent: the model's best training value) and the predicted mean at ``x``.

    As in SOAR, at the arg-min training point itself the incumbent is the
    prediction there, and ``EI = 0`` where ``s = 0``.
    """
    x = np.atleast_2d(x)
    mu, s2 = model.predict(x)
    best = int(np.argmin(model.y_train))
    y_star = np.full(len(x), model.y_train[best])
    at_best = np.all(x == model.x_points[best], axis=1)
    y_star[at_best] = mu[at_best]
    s = np.sqrt(s2)
    ei = np.zeros(len(x))
    pos = s > 0
    gain = y_star[pos] - mu[pos]
    u = gain / s[pos]
    ei[pos] = gain * norm.cdf(u) + s[pos] * norm.pdf(u)
    return np.maximum(ei, 0.0), mu


def _nugget(r0: NDArray[np.float64]) -> float:
    """The nugget that caps ``cond(R0 + delta I)`` near ``e^13`` (``r0``: lower triangle)."""
    eig = np.linalg.eigvalsh(r0, UPLO="L")
    lam_max = float(eig[-1])
    smallest = float(np.min(np.abs(eig)))
    cap = np.exp(LOG_COND_CAP)
    if smallest == 0:
        return lam_max / (cap - 1)
    kappa = float(np.max(np.abs(eig))) / smallest
    return max(0.0, lam_max * (kappa - cap) / (kappa * (cap - 1)))


def _fit_theta(
    pairs: _Pairs,
    y: NDArray[np.float64],
    nugget: float,
    theta0: NDArray[np.float64],
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Minimise the concentrated likelihood over ``log theta``; retry once from a random start."""
    best: list[tuple[float, NDArray[np.float64]]] = []

    def objective(log_theta: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        theta = np.exp(log_theta)
        value, grad = _likelihood(theta, pairs, y, nugget)
        if not best or value < best[0][0]:
            best[:] = [(value, theta)]
        return value, grad * theta

    starts = [(theta0, THETA_MIN), (rng.random(len(theta0)), THETA_MIN_RETRY)]
    for start, floor in starts:
        lower = np.log(floor)
        begin = np.maximum(np.log(np.maximum(start, floor)), lower)
        try:
            # a line search may try theta = inf (theta is unbounded above): the correlation
            # matrix is then non-finite, a LinAlgError below, not a warning for the user
            with np.errstate(over="ignore", invalid="ignore"):
                result = minimize(
                    objective,
                    begin,
                    jac=True,
                    method="L-BFGS-B",
                    bounds=[(lower, None)] * len(begin),
                    options={"maxiter": MAX_ITER},
                )
        except LinAlgError:
            continue
        return np.exp(result.x)
    return best[0][1] if best else theta0


def _likelihood(
    theta: NDArray[np.float64], pairs: _Pairs, y: NDArray[np.float64], nugget: float
) -> tuple[float, NDArray[np.float64]]:
    """``k ln sigma2 + ln det C`` and its gradient in ``theta``; raises ``LinAlgError``.

    The gradient is ``-sum_ij (C^-1 - alpha alpha' / sigma2)_ij R_ij (x_ih - x_jh)^2``, summed
    over the pairs ``i > j`` and doubled (the diagonal terms vanish). LAPACK's ``potri`` gives
    ``C^-1`` from the Cholesky factor at a third of the cost of solving against ``I``.
    """
    k = len(y)
    c, r = pairs.correlation(theta, nugget)
    if not np.all(np.isfinite(r)):
        raise LinAlgError("non-finite correlation matrix")
    chol = _cholesky(c)
    solved, _ = dpotrs(chol, np.stack([np.ones(k), y], axis=1), lower=1)
    c_inv_one, c_inv_y = solved[:, 0], solved[:, 1]
    beta = float(c_inv_one @ y / c_inv_one.sum())
    alpha = c_inv_y - beta * c_inv_one
    sigma2 = float((y - beta) @ alpha) / k
    if not sigma2 > 0:
        raise LinAlgError("non-positive process variance")
    value = k * np.log(sigma2) + 2 * np.sum(np.log(np.diag(chol)))
    c_inv, _ = dpotri(chol, lower=1)
    rows, cols = pairs.rows, pairs.cols
    w = (c_inv[rows, cols] - alpha[rows] * alpha[cols] / sigma2) * r
    return float(value), -2.0 * (w @ pairs.sq)


def _cholesky(c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower Cholesky factor of ``c`` (its lower triangle is read); raises ``LinAlgError``."""
    chol, info = dpotrf(c, lower=1, clean=1)
    if info != 0:
        raise LinAlgError("correlation matrix is not positive definite")
    return chol


def _model(
    x: NDArray[np.float64],
    x_min: NDArray[np.float64],
    x_scale: NDArray[np.float64],
    z: NDArray[np.float64],
    y: NDArray[np.float64],
    theta: NDArray[np.float64],
    nugget: float,
    pairs: _Pairs,
) -> KrigingModel:
    k = len(y)
    chol = _cholesky(pairs.correlation(theta, nugget)[0])
    c_inv_one = cho_solve((chol, True), np.ones(k), check_finite=False)
    one_c_inv_one = float(c_inv_one.sum())
    if np.ptp(y) == 0:  # exactly the constant, with zero variance
        beta, alpha, sigma2 = float(y[0]), np.zeros(k), 0.0
    else:
        beta = float(c_inv_one @ y / one_c_inv_one)
        alpha = cho_solve((chol, True), y - beta, check_finite=False)
        sigma2 = max(float((y - beta) @ alpha) / k, 0.0)
    return KrigingModel(
        x, x_min, x_scale, z, y, theta, nugget, beta, sigma2, chol, alpha, c_inv_one, one_c_inv_one
    )
