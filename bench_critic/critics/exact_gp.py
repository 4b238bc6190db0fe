"""A global exact GP critic (EXACT-GP): the baseline the local GP is compared with, and its builder."""

from __future__ import annotations

import gpytorch
import numpy as np
import torch

from bench_critic.critics.context import CriticContext
from bench_critic.critics.gp_model import (
    FAR_QUANTILE,
    GP_CHUNK,
    GPCritic,
    as_matrix,
    as_targets,
    check_queries,
    fit_on_subsample,
    fixed_model,
)


class ExactGPCritic:
    """A global exact GP critic: one gpytorch ExactGP on a seeded subsample of at most ``n_max`` points.

    The baseline the local GP is compared with: same kernel (ARD RBF on normalized inputs), hyperparameters
    fitted by :func:`fit_hyperparameters` on the same subsample the GP is then conditioned on, and the same
    pessimistic constant prior mean ``mean_far`` (see :class:`LocalGP`) rather than the fitted constant, so
    both critics mean the same thing far from the data.
    """

    def __init__(self, x_train: np.ndarray, e_train: np.ndarray, n_max: int, seed: int, iters: int = 100,
                 lr: float = 0.1, far_quantile: float = FAR_QUANTILE, fast_pred_var: bool = False):
        """Fit and condition the GP.

        Args:
            x_train: (N, D) raw training inputs (the scaler is fitted on all of them).
            e_train: (N,) training errors.
            n_max: Subsample size, both for the marginal-likelihood fit and for the conditioning set.
            seed: Seeds the subsample and the fit (see :func:`fit_hyperparameters`).
            iters: Adam steps.
            lr: Adam learning rate.
            far_quantile: Quantile of the training errors used as the prior mean.
            fast_pred_var: Use gpytorch's LOVE variances (approximate, faster for large ``n_max``).
        """
        self.hyper, self.scaler, idx = fit_on_subsample(x_train, e_train, n_max, seed, iters, lr, None, far_quantile)
        x = as_matrix(x_train, "x_train")
        e = as_targets(e_train, len(x))
        self.dim = x.shape[1]
        self.n_train = len(idx)
        self._fast_pred_var = fast_pred_var
        xs = torch.from_numpy(self.scaler.apply(x[idx]))
        ys = torch.from_numpy(e[idx])
        self._model = fixed_model(xs, ys, self.hyper)  # the gpytorch reference (``predict_gpytorch``)
        # The posterior's train-side factors, once: gpytorch rebuilds its prediction cache per call in this
        # setting (~90 ms per single query at 1,000 points in 87-D), which a planner querying edge by edge
        # cannot afford. Same model, same Cholesky: exact, not an approximation.
        self._ls = torch.from_numpy(self.hyper.lengthscales.copy())
        self._x = xs / self._ls
        gram = self._rbf(self._x, self._x) + self.hyper.noise * torch.eye(len(xs), dtype=torch.float64)
        self._chol = torch.linalg.cholesky(gram)
        self._alpha = torch.cholesky_solve((ys - self.hyper.mean_far)[:, None], self._chol)[:, 0]

    def _rbf(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
        return self.hyper.outputscale * torch.exp(-0.5 * sq.clamp_min(0.0))

    def predict(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and latent variance of the error at each query.

        Args:
            queries: (B, D) or (D,) raw queries.

        Returns:
            ``(mean, var)``, each (B,) float64; ``var`` excludes the observation noise.

        Raises:
            ValueError: a query of the wrong dimension, or with NaN/inf.
        """
        q = torch.from_numpy(self.scaler.apply(check_queries(queries, self.dim)))
        if len(q) == 0:
            return np.empty(0), np.empty(0)
        means, variances = [], []
        with torch.no_grad():
            for start in range(0, len(q), GP_CHUNK):
                cross = self._rbf(q[start:start + GP_CHUNK] / self._ls, self._x)  # (b, n)
                means.append(self.hyper.mean_far + cross @ self._alpha)
                v = torch.linalg.solve_triangular(self._chol, cross.T, upper=False)
                variances.append((self.hyper.outputscale - (v * v).sum(0)).clamp_min(0.0))
        return torch.cat(means).numpy(), torch.cat(variances).numpy()

    def predict_gpytorch(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same posterior through gpytorch (the reference ``predict`` is tested against)."""
        q = torch.from_numpy(self.scaler.apply(check_queries(queries, self.dim)))
        if len(q) == 0:
            return np.empty(0), np.empty(0)
        means, variances = [], []
        # Cholesky for the train-train solve (exact, deterministic) instead of CG beyond 800 points.
        with (torch.no_grad(), gpytorch.settings.max_cholesky_size(self.n_train + 1),
              gpytorch.settings.fast_pred_var(self._fast_pred_var)):
            for start in range(0, len(q), GP_CHUNK):
                post = self._model(q[start:start + GP_CHUNK])
                means.append(post.mean)
                variances.append(post.variance)
        return torch.cat(means).numpy(), torch.cat(variances).numpy()

    def predict_mean(self, queries: np.ndarray) -> np.ndarray:
        """Posterior mean error at each query, (B,) float64."""
        return self.predict(queries)[0]


def build_exact(ctx: CriticContext, options=None) -> GPCritic:
    x, e = ctx.samples.queries(True), ctx.samples.targets(True)
    return GPCritic(ExactGPCritic(x, e, ctx.config.exact_gp_points, ctx.seed), True)
