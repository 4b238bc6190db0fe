"""The paper's local GP critic (batched), its slow gpytorch reference, and the builders of CRITIC, H-CRITIC and
the repaired H-CRITICs (registered, with their settings, in critics/registry.py).

CRITIC queries (x, u, n); H-CRITIC appends the n_h past actions (the paper's history input). Both fit one set
of ARD hyperparameters on a subsample (``critics.hyper_subsample``) and condition on the ``critics.k`` nearest
training samples of every query.
"""

from __future__ import annotations

from typing import Literal

import gpytorch
import numpy as np
import torch

from bench_critic.critics.context import CriticContext
from bench_critic.critics.gp_model import (
    GP_CHUNK,
    GPCritic,
    GPHyper,
    as_matrix,
    as_targets,
    batched_cholesky,
    blockwise_lengthscales,
    check_queries,
    fit_hyperparameters,
    fixed_model,
)
from bench_critic.critics.neighbours import NearestNeighbours, NeighbourIndex
from bench_critic.critics.options import HNSWOptions, LocalGPOptions, RepairedOptions
from bench_critic.standardize import Standardizer

Metric = Literal["standardized", "kernel"]


class LocalGP:
    """The paper's local GP critic, batched: per query, GP regression on its K nearest training points.

    Per query y: find its K nearest neighbours among the N training points (Euclidean, normalized inputs),
    condition an ARD RBF GP with the global hyperparameters ``hyper`` on them, and return the posterior mean
    and latent variance at y. All queries of a batch share one neighbour search and one batched Cholesky of
    (B, K, K) kernel matrices.

    Prior mean -- a deliberate departure from the paper. The paper's GP has zero prior mean, so far from the
    data its predicted error falls to 0: the lowest error there is, which rewards a planner for leaving the
    data it was trained on. Here the prior mean is the constant ``hyper.mean_far`` (by default the 90th
    percentile of the training errors): near data the neighbours dominate and the mean is essentially the
    data's; far from all data the kernel weights vanish and the prediction reverts to a pessimistic (high)
    error, while the variance rises to ``hyper.outputscale``.
    """

    def __init__(self, x_train: np.ndarray, e_train: np.ndarray, k: int, hyper: GPHyper, scaler: Standardizer,
                 neighbour_index: NeighbourIndex = "auto", metric: Metric = "standardized",
                 hnsw: HNSWOptions | None = None, seed: int = 0):
        """Index the training data.

        Args:
            x_train: (N, D) raw training inputs.
            e_train: (N,) training errors.
            k: Neighbours per query, 1 <= k <= N.
            hyper: Global GP hyperparameters (for inputs normalized by ``scaler``).
            scaler: Input normalization, shared by the neighbour search and the kernel.
            neighbour_index: ``"kdtree"`` (scipy cKDTree), ``"brute"`` (chunked torch matmul + topk), or
                ``"auto"``: the k-d tree when D <= KDTREE_MAX_DIM, brute force otherwise -- all exact; or
                ``"hnsw"``: approximate (faiss's HNSW graph, the ``ann`` extra; critics/neighbours.py).
            metric: where the neighbours are nearest: ``"standardized"`` inputs (the paper's Euclidean
                distance), or ``"kernel"``: the standardized inputs divided by the fitted lengthscales -- the
                K points the kernel itself weighs most.
            hnsw: The HNSW graph's settings (``"hnsw"`` only; its defaults when None).
            seed: The HNSW graph's level draws (``"hnsw"`` only).
        """
        x = as_matrix(x_train, "x_train")
        e = as_targets(e_train, len(x))
        dim = x.shape[1]
        if hyper.dim != dim or scaler.dim != dim:
            raise ValueError(f"dimensions disagree: inputs {dim}, hyper {hyper.dim}, scaler {scaler.dim}")
        self.k = k
        self.hyper = hyper
        self.scaler = scaler
        self.dim = dim
        if metric not in ("standardized", "kernel"):
            raise ValueError(f"metric must be 'standardized' or 'kernel', got {metric!r}")
        self.metric = metric
        self._xn = torch.from_numpy(np.ascontiguousarray(scaler.apply(x)))
        # The kernel only ever sees x / lengthscale: divide once here instead of per query.
        self._ls = torch.from_numpy(hyper.lengthscales.copy())
        self._xs = self._xn / self._ls
        self.index = NearestNeighbours(self._xn if metric == "standardized" else self._xs, k, neighbour_index,
                                       hnsw=hnsw, seed=seed)
        self._e = torch.from_numpy(e)

    @property
    def n_train(self) -> int:
        """The number of training points N."""
        return int(self._xn.shape[0])

    def neighbours(self, queries: np.ndarray) -> np.ndarray:
        """Indices of each query's K nearest training points.

        Args:
            queries: (B, D) or (D,) raw queries.

        Returns:
            (B, K) int64 training-row indices, nearest first.
        """
        qn = self.scaler.apply(check_queries(queries, self.dim))
        return self._search(qn, self._scaled(qn)).numpy()

    def _scaled(self, qn: np.ndarray) -> torch.Tensor:
        """Standardized queries divided by the lengthscales: what the kernel sees, and the kernel metric's points."""
        return torch.from_numpy(qn) / self._ls

    def _search(self, qn: np.ndarray, qs: torch.Tensor) -> torch.Tensor:
        """The neighbours of the standardized queries ``qn`` (``qs``: the same, scaled) in this GP's metric."""
        return self.index.search(qn if self.metric == "standardized" else qs.numpy())

    @property
    def neighbour_index(self) -> str:
        """``"kdtree"``, ``"brute"`` or ``"hnsw"``: the search this GP got (``"auto"`` resolved by dimension)."""
        return self.index.index

    @property
    def brute_rechecks(self) -> int:
        """Queries whose float32 screen was not certified and were searched again in float64."""
        return self.index.brute_rechecks

    def predict(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and latent variance of the error at each query.

        Args:
            queries: (B, D) or (D,) raw queries.

        Returns:
            ``(mean, var)``, each (B,) float64. ``var`` is the variance of the latent error function (add
            ``hyper.noise`` for that of a new noisy observation).

        Raises:
            ValueError: a query of the wrong dimension, or with NaN/inf.
        """
        qn = self.scaler.apply(check_queries(queries, self.dim))
        qs = self._scaled(qn)  # once, for the search (kernel metric) and the kernel
        idx = self._search(qn, qs)
        means, variances = [], []
        with torch.no_grad():
            for start in range(0, len(qn), GP_CHUNK):
                m, v = self._solve(qs[start:start + GP_CHUNK], idx[start:start + GP_CHUNK])
                means.append(m)
                variances.append(v)
        if not means:
            return np.empty(0), np.empty(0)
        return torch.cat(means).numpy(), torch.cat(variances).numpy()

    def predict_mean(self, queries: np.ndarray) -> np.ndarray:
        """Posterior mean error at each query, (B,) float64 (see :meth:`predict`)."""
        return self.predict(queries)[0]

    def _solve(self, qs: torch.Tensor, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Batched GP posterior at lengthscale-scaled queries ``qs`` (b, D) given neighbour rows ``idx`` (b, K)."""
        s, noise, m0 = self.hyper.outputscale, self.hyper.noise, self.hyper.mean_far
        xs = self._xs[idx]  # (b, K, D)
        sq = (xs * xs).sum(-1)  # (b, K)
        # Pairwise squared distances by the Gram identity: a (b, K, K, D) difference tensor would be ~D times
        # larger; float64 keeps the cancellation error far below the 1e-4 agreement with gpytorch.
        d2 = (sq[:, :, None] + sq[:, None, :] - 2.0 * torch.bmm(xs, xs.transpose(1, 2))).clamp_min_(0.0)
        kxx = torch.exp(d2.mul_(-0.5)).mul_(s)
        kxx.diagonal(dim1=1, dim2=2).add_(noise)
        kq = torch.exp(-0.5 * ((xs - qs[:, None, :]) ** 2).sum(-1)) * s  # (b, K)
        chol = batched_cholesky(kxx, s)
        r = (self._e[idx] - m0).unsqueeze(-1)  # residuals from the pessimistic prior mean
        alpha = torch.cholesky_solve(r, chol)  # (b, K, 1)
        mean = m0 + (kq * alpha.squeeze(-1)).sum(-1)
        v = torch.linalg.solve_triangular(chol, kq.unsqueeze(-1), upper=False)
        var = (s - (v * v).sum((-2, -1))).clamp_min(0.0)  # round-off can push it just below 0 next to data
        return mean, var


def reference_local_gp_predict(x_train: np.ndarray, e_train: np.ndarray, query: np.ndarray, k: int,
                               hyper: GPHyper, scaler: Standardizer) -> tuple[float, float]:
    """The local GP's prediction at ONE query, computed the slow, obvious way with gpytorch itself.

    Exact brute-force neighbours (numpy, explicit differences), a fresh ExactGP on them with ``hyper``
    loaded (mean constant = ``mean_far``, likelihood noise = ``hyper.noise``), evaluated in eval mode. It is
    the oracle :class:`LocalGP` is tested against, and the per-query cost a naive implementation pays.

    Args:
        x_train: (N, D) raw training inputs.
        e_train: (N,) training errors.
        query: (D,) raw query.
        k: Neighbours.
        hyper: GP hyperparameters.
        scaler: Input normalization.

    Returns:
        ``(mean, var)``: posterior mean and latent variance at ``query``.
    """
    x = as_matrix(x_train, "x_train")
    e = as_targets(e_train, len(x))
    q = check_queries(query, x.shape[1])
    if q.shape[0] != 1:
        raise ValueError(f"reference_local_gp_predict takes one query, got {q.shape[0]}")
    xn, qn = scaler.apply(x), scaler.apply(q)
    nearest = np.argsort(((xn - qn) ** 2).sum(axis=1), kind="stable")[:k]
    model = fixed_model(torch.from_numpy(xn[nearest]), torch.from_numpy(e[nearest]), hyper)
    with torch.no_grad(), gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(k + 1):
        post = model(torch.from_numpy(qn))
        return float(post.mean[0]), float(post.variance[0])


def build_local(ctx: CriticContext, with_history: bool, options: LocalGPOptions) -> GPCritic:
    """A local GP critic on the context's samples, with or without the history input, with ``options``' repairs."""
    x = ctx.samples.queries(with_history)
    target = "future+history" if with_history and options.target == "paper" else "future"
    e = ctx.samples.target(target)
    scaler = Standardizer.fit(x)
    state_block = x.shape[1] - 2 * ctx.samples.history.shape[1] if with_history else x.shape[1]
    blocks = [state_block, x.shape[1] - state_block] if with_history else [x.shape[1]]
    init = blockwise_lengthscales(blocks) if options.init == "blockwise" else None
    hyper = fit_hyperparameters(x, e, ctx.config.hyper_subsample, ctx.seed, scaler=scaler, init_lengthscales=init)
    gp = LocalGP(x, e, ctx.config.k, hyper, scaler, metric=options.neighbours, neighbour_index=options.neighbour_index,
                 hnsw=options.hnsw, seed=ctx.seed)
    return GPCritic(gp, with_history, target)


def build_critic(ctx: CriticContext, options: LocalGPOptions) -> GPCritic:
    return build_local(ctx, False, options)


def build_h_critic(ctx: CriticContext, options: LocalGPOptions) -> GPCritic:
    return build_local(ctx, True, options)


def build_h_critic_repaired(ctx: CriticContext, options: RepairedOptions) -> GPCritic:
    return build_local(ctx, True, options)
