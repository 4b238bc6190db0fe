"""Gaussian-process critics: the paper's local GP (batched), a global exact GP, and a slow gpytorch reference."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import gpytorch
import numpy as np
import torch
from scipy.spatial import cKDTree

NeighbourIndex = Literal["auto", "kdtree", "brute"]

KDTREE_MAX_DIM = 16
"""Largest input dimension for which ``"auto"`` picks a k-d tree: above ~16-D a k-d tree visits most leaves
and loses to one dense matmul (CRITIC's 7-D queries get the tree, H-CRITIC's 87-D ones brute force)."""

_BRUTE_ELEMENTS = 1 << 23  # distance-matrix entries per brute-force chunk (32 MiB of float32)
_U32 = 2.0**-24  # float32 unit roundoff
_GP_CHUNK = 1024  # queries per batched Cholesky: (1024, K, D) gathers stay small even at K=50, D=87
_JITTER_TRIES = 4  # jitter escalations (x10 each, from 1e-10 * outputscale) before a Cholesky failure is an error
_DEFAULT_FAR_QUANTILE = 0.9


@dataclass(frozen=True, eq=False)
class InputScaler:
    """Per-column mean and standard deviation of the training inputs (columns with no spread get a scale of 1).

    Attributes:
        mean: (D,) column means.
        std: (D,) column standard deviations, 1 where a column is constant.
    """

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> InputScaler:
        """Fit the scaler on training inputs.

        Args:
            x: (N, D) training inputs, finite.

        Returns:
            The scaler of ``x``'s columns.
        """
        x = _as_matrix(x, "x")
        if len(x) == 0:
            raise ValueError("cannot fit an InputScaler on zero rows")
        std = x.std(axis=0)
        # A constant column (e.g. a fixed step count) carries no distance information; scale 1 keeps it finite.
        std = np.where(std > 1e-12, std, 1.0)
        return cls(x.mean(axis=0), std)

    @property
    def dim(self) -> int:
        """The input dimension D."""
        return int(self.mean.shape[0])

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Normalize inputs.

        Args:
            x: (..., D) raw inputs.

        Returns:
            (..., D) float64 array ``(x - mean) / std``.
        """
        return (np.asarray(x, dtype=np.float64) - self.mean) / self.std


@dataclass(frozen=True)
class GPHyper:
    """Hyperparameters of an ARD RBF GP on normalized inputs, in the units of the error targets.

    Attributes:
        lengthscales: (D,) ARD lengthscales in normalized-input units.
        outputscale: Prior variance of the latent error function.
        noise: Observation-noise variance.
        mean_far: Constant prior mean, the prediction far from any data (a high quantile of the training
            errors, so that leaving the data is predicted to be costly; see :class:`LocalGP`).
    """

    lengthscales: np.ndarray
    outputscale: float
    noise: float
    mean_far: float

    def __post_init__(self) -> None:
        ls = np.array(self.lengthscales, dtype=np.float64).reshape(-1)
        if ls.size == 0 or not np.all(np.isfinite(ls)) or np.any(ls <= 0):
            raise ValueError(f"lengthscales must be a non-empty vector of positive finite values, got {ls}")
        ls.flags.writeable = False  # frozen means frozen: nobody mutates the fitted lengthscales in place
        object.__setattr__(self, "lengthscales", ls)
        for name in ("outputscale", "noise"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
            object.__setattr__(self, name, value)
        mean_far = float(self.mean_far)
        if not math.isfinite(mean_far):
            raise ValueError(f"mean_far must be finite, got {mean_far}")
        object.__setattr__(self, "mean_far", mean_far)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GPHyper):
            return NotImplemented
        return (np.array_equal(self.lengthscales, other.lengthscales) and self.outputscale == other.outputscale
                and self.noise == other.noise and self.mean_far == other.mean_far)

    def __hash__(self) -> int:
        return hash((self.lengthscales.tobytes(), self.outputscale, self.noise, self.mean_far))

    @property
    def dim(self) -> int:
        """The input dimension D."""
        return int(self.lengthscales.shape[0])


class _ExactGPModel(gpytorch.models.ExactGP):
    """ConstantMean + ScaleKernel(RBFKernel(ARD)): the one GP model every function here builds."""

    def __init__(self, x: torch.Tensor, y: torch.Tensor, likelihood: gpytorch.likelihoods.GaussianLikelihood):
        super().__init__(x, y, likelihood)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=x.shape[-1]))

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def _as_matrix(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"{name} must be 2-D (N, D), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return x


def _as_targets(e: np.ndarray, n: int) -> np.ndarray:
    e = np.asarray(e, dtype=np.float64).reshape(-1)
    if e.shape[0] != n:
        raise ValueError(f"expected {n} error targets (one per input row), got {e.shape[0]}")
    if not np.all(np.isfinite(e)):
        raise ValueError("error targets contain NaN or inf")
    return e


def _check_queries(queries: np.ndarray, dim: int) -> np.ndarray:
    """Queries as a (B, D) float64 array; a single (D,) query becomes (1, D). Refuses what the GP cannot use."""
    q = np.asarray(queries, dtype=np.float64)
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2:
        raise ValueError(f"queries must be (B, D) or (D,), got shape {q.shape}")
    if q.shape[1] != dim:
        raise ValueError(f"queries have the wrong dimension: expected {dim}, got {q.shape[1]}")
    if not np.all(np.isfinite(q)):
        # A NaN would silently pick arbitrary neighbours (k-d tree) or poison a whole chunk (matmul).
        raise ValueError("queries contain NaN or inf")
    return q


def _subsample(n: int, n_subsample: int, seed: int) -> np.ndarray:
    """Sorted row indices of a seeded random subsample (all rows when ``n_subsample >= n``)."""
    if n_subsample < 2:
        raise ValueError(f"n_subsample must be at least 2, got {n_subsample}")
    if n_subsample >= n:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=n_subsample, replace=False))


def _set_hyper(model: _ExactGPModel, hyper: GPHyper) -> None:
    """Load ``hyper`` into a model (in its constrained parametrization); the mean constant becomes mean_far."""
    dtype = torch.float64
    model.covar_module.base_kernel.lengthscale = torch.tensor(hyper.lengthscales, dtype=dtype).reshape(1, -1)
    model.covar_module.outputscale = torch.tensor(hyper.outputscale, dtype=dtype)
    model.mean_module.constant = torch.tensor(hyper.mean_far, dtype=dtype)
    model.likelihood.noise = torch.tensor([hyper.noise], dtype=dtype)


def _fixed_model(x: torch.Tensor, y: torch.Tensor, hyper: GPHyper) -> _ExactGPModel:
    """An eval-mode ExactGP on (x, y) with ``hyper`` loaded.

    Its noise constraint is loosened from gpytorch's default (>= 1e-4) because ``hyper.noise`` is in target
    units and may legitimately be smaller than 1e-4 (errors with a small spread).
    """
    likelihood = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=gpytorch.constraints.GreaterThan(1e-12))
    model = _ExactGPModel(x, y, likelihood).double()
    _set_hyper(model, hyper)
    model.eval()
    likelihood.eval()
    return model


def fit_hyperparameters(x: np.ndarray, e: np.ndarray, n_subsample: int, seed: int, iters: int = 100,
                        lr: float = 0.1, scaler: InputScaler | None = None,
                        far_quantile: float = _DEFAULT_FAR_QUANTILE) -> GPHyper:
    """Fit ARD RBF hyperparameters by exact marginal likelihood on a seeded subsample.

    The model is ``ConstantMean + ScaleKernel(RBFKernel(ard_num_dims=D))`` on normalized inputs, trained with
    Adam on the negative exact marginal log likelihood, in float64. Hyperparameters are global (one set for
    all local GPs), as in the paper; fitting them on a few thousand random points costs O(n^3) per step,
    which is why the subsample exists.

    Choices, and why:

    * Targets are standardized for the fit and the learned outputscale/noise mapped back to target units, so
      a fixed Adam schedule (``lr``, ``iters``) behaves the same whether errors are in mm or m.
    * Lengthscales start at sqrt(D), the typical distance between normalized points: gpytorch's default
      (0.69) makes every pair of points uncorrelated in 87-D, where the lengthscale gradient vanishes.
    * Cholesky is forced for every solve (``max_cholesky_size``): exact MLL gradients and no random probe
      vectors, so the result is deterministic and not a stochastic estimate.
    * ``mean_far`` is the ``far_quantile`` quantile of *all* training errors, not the fitted constant mean;
      it is the pessimistic prior that :class:`LocalGP` and :class:`ExactGPCritic` revert to off the data.

    Args:
        x: (N, D) raw training inputs.
        e: (N,) training errors.
        n_subsample: Points the marginal likelihood is fitted on (all N when larger than N).
        seed: Seeds the subsample (numpy Generator) and torch (inside a forked RNG, leaving global state alone).
        iters: Adam steps.
        lr: Adam learning rate.
        scaler: Input normalization; fitted on ``x`` when None (pass the one the critic will use).
        far_quantile: Quantile of the training errors used as ``mean_far``.

    Returns:
        The fitted hyperparameters, in target units, for inputs normalized by ``scaler``.
    """
    hyper, _, _ = _fit(x, e, n_subsample, seed, iters, lr, scaler, far_quantile)
    return hyper


def _fit(x: np.ndarray, e: np.ndarray, n_subsample: int, seed: int, iters: int, lr: float,
         scaler: InputScaler | None, far_quantile: float) -> tuple[GPHyper, InputScaler, np.ndarray]:
    """:func:`fit_hyperparameters`, also returning the scaler and the subsample's row indices."""
    x = _as_matrix(x, "x")
    e = _as_targets(e, len(x))
    if iters < 1:
        raise ValueError(f"iters must be at least 1, got {iters}")
    if not 0.0 <= far_quantile <= 1.0:
        raise ValueError(f"far_quantile must be in [0, 1], got {far_quantile}")
    scaler = InputScaler.fit(x) if scaler is None else scaler
    if scaler.dim != x.shape[1]:
        raise ValueError(f"scaler has dimension {scaler.dim}, inputs have {x.shape[1]}")
    idx = _subsample(len(x), n_subsample, seed)
    xs = torch.from_numpy(scaler.apply(x[idx]))
    e_sub = e[idx]
    e_mean, e_std = float(e_sub.mean()), float(e_sub.std())
    e_std = e_std if e_std > 1e-12 else 1.0
    ys = torch.from_numpy((e_sub - e_mean) / e_std)
    dim = x.shape[1]

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        likelihood = gpytorch.likelihoods.GaussianLikelihood()
        model = _ExactGPModel(xs, ys, likelihood).double()
        model.covar_module.base_kernel.lengthscale = torch.full((1, dim), math.sqrt(dim), dtype=torch.float64)
        model.covar_module.outputscale = torch.tensor(1.0, dtype=torch.float64)
        likelihood.noise = torch.tensor([0.1], dtype=torch.float64)
        model.train()
        likelihood.train()
        optimizer = torch.optim.Adam(model.parameters(), lr=lr)  # likelihood is a submodule: its noise is included
        mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
        with gpytorch.settings.max_cholesky_size(len(idx) + 1):
            for _ in range(iters):
                optimizer.zero_grad()
                loss = -mll(model(xs), ys)
                loss.backward()
                optimizer.step()

    with torch.no_grad():
        lengthscales = model.covar_module.base_kernel.lengthscale.reshape(-1).numpy().copy()
        outputscale = float(model.covar_module.outputscale) * e_std**2
        noise = float(likelihood.noise.reshape(-1)[0]) * e_std**2
    hyper = GPHyper(lengthscales, outputscale, noise, float(np.quantile(e, far_quantile)))
    return hyper, scaler, idx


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

    def __init__(self, x_train: np.ndarray, e_train: np.ndarray, k: int, hyper: GPHyper, scaler: InputScaler,
                 neighbour_index: NeighbourIndex = "auto"):
        """Index the training data.

        Args:
            x_train: (N, D) raw training inputs.
            e_train: (N,) training errors.
            k: Neighbours per query, 1 <= k <= N.
            hyper: Global GP hyperparameters (for inputs normalized by ``scaler``).
            scaler: Input normalization, shared by the neighbour search and the kernel.
            neighbour_index: ``"kdtree"`` (scipy cKDTree), ``"brute"`` (chunked torch matmul + topk), or
                ``"auto"``: the k-d tree when D <= KDTREE_MAX_DIM, brute force otherwise.
        """
        x = _as_matrix(x_train, "x_train")
        e = _as_targets(e_train, len(x))
        n, dim = x.shape
        if not 1 <= k <= n:
            raise ValueError(f"k must be in [1, {n}] (the number of training points), got {k}")
        if hyper.dim != dim or scaler.dim != dim:
            raise ValueError(f"dimensions disagree: inputs {dim}, hyper {hyper.dim}, scaler {scaler.dim}")
        if neighbour_index == "auto":
            neighbour_index = "kdtree" if dim <= KDTREE_MAX_DIM else "brute"
        if neighbour_index not in ("kdtree", "brute"):
            raise ValueError(f"neighbour_index must be 'auto', 'kdtree' or 'brute', got {neighbour_index!r}")
        self.k = k
        self.hyper = hyper
        self.scaler = scaler
        self.neighbour_index: Literal["kdtree", "brute"] = neighbour_index
        self.dim = dim
        xn = scaler.apply(x)
        self._xn = torch.from_numpy(np.ascontiguousarray(xn))
        # The kernel only ever sees x / lengthscale: divide once here instead of per query.
        self._ls = torch.from_numpy(hyper.lengthscales.copy())
        self._xs = self._xn / self._ls
        self._e = torch.from_numpy(e)
        self._tree: cKDTree | None = None
        self.brute_rechecks = 0  # queries whose float32 screen was not certified and were searched in float64
        if neighbour_index == "kdtree":
            self._tree = cKDTree(xn)
        else:
            sqnorm = (self._xn * self._xn).sum(dim=1)
            # float32 copies for the screening matmul (half the memory traffic and ~1.7x the speed of float64).
            self._xn32 = self._xn.float()
            self._sqnorm32 = sqnorm.float()
            self._sqnorm = sqnorm
            self._max_norm = float(sqnorm.max().sqrt()) * (1 + 1e-6)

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
        qn = self.scaler.apply(_check_queries(queries, self.dim))
        return self._neighbours(qn).numpy()

    def _neighbours(self, qn: np.ndarray) -> torch.Tensor:
        if len(qn) == 0:
            return torch.empty((0, self.k), dtype=torch.int64)
        if self._tree is not None:
            # workers=1: the planner may already run one search per core; the caller owns the parallelism.
            _, idx = self._tree.query(qn, k=self.k, workers=1)
            return torch.from_numpy(np.asarray(idx, dtype=np.int64).reshape(len(qn), self.k))
        return self._brute_neighbours(torch.from_numpy(qn))

    def _brute_neighbours(self, q: torch.Tensor) -> torch.Tensor:
        """Exact K nearest neighbours by a float32 matmul screen, re-ranked and certified in float64.

        The screen keeps the C = 2K + 16 smallest float32 values of |x|^2 - 2 q.x (|q|^2 cannot change a
        row's ranking). Those C candidates are re-ranked by exact float64 distances. The result is certified
        exact when the K-th exact distance is below every non-candidate's smallest possible exact distance:
        the C-th float32 value minus a worst-case float32 error bound (rounding of the inputs, a length-D dot
        product, the addition). Rows that fail the check (near-duplicate points, far-away queries) are
        searched again entirely in float64 -- rare, and counted in ``brute_rechecks``.
        """
        n, k = self.n_train, self.k
        c = min(n, 2 * k + 16)
        # Reduced-precision float32 matmuls (bf16/tf32 modes) would void the error bound: stay in float64.
        screen = torch.get_float32_matmul_precision() == "highest" and c < n
        rows = max(1, _BRUTE_ELEMENTS // n)  # bounds the (rows, N) distance block
        bound_factor = 2.0 * (self.dim + 4) * _U32
        out = []
        for start in range(0, len(q), rows):
            block = q[start:start + rows]
            if not screen:
                out.append(self._exact_brute(block))
                continue
            d32 = torch.addmm(self._sqnorm32, block.float(), self._xn32.T, alpha=-2.0)
            cand_d32, cand = torch.topk(d32, c, dim=1, largest=False, sorted=True)
            diff = self._xn[cand] - block[:, None, :]  # explicit differences: no cancellation in the re-rank
            exact, order = torch.sort((diff * diff).sum(-1), dim=1, stable=True)
            top = cand.gather(1, order[:, :k])
            qnorm = block.norm(dim=1)
            bound = bound_factor * (self._max_norm + qnorm) ** 2
            qq = qnorm * qnorm
            safe = exact[:, k - 1] - qq < cand_d32[:, -1].double() - bound
            if not bool(safe.all()):
                unsafe = ~safe
                top[unsafe] = self._exact_brute(block[unsafe])
                self.brute_rechecks += int(unsafe.sum())
            out.append(top)
        return torch.cat(out)

    def _exact_brute(self, block: torch.Tensor) -> torch.Tensor:
        """K nearest neighbours of ``block`` by a float64 matmul, re-ranked by explicit differences."""
        d = torch.addmm(self._sqnorm, block, self._xn.T, alpha=-2.0)
        c = min(self.n_train, 2 * self.k + 16)  # a margin against the Gram identity's float64 cancellation
        cand = torch.topk(d, c, dim=1, largest=False, sorted=True).indices
        diff = self._xn[cand] - block[:, None, :]
        order = torch.sort((diff * diff).sum(-1), dim=1, stable=True).indices
        return cand.gather(1, order[:, :self.k])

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
        qn = self.scaler.apply(_check_queries(queries, self.dim))
        idx = self._neighbours(qn)
        qs = torch.from_numpy(qn) / self._ls
        means, variances = [], []
        with torch.no_grad():
            for start in range(0, len(qn), _GP_CHUNK):
                m, v = self._solve(qs[start:start + _GP_CHUNK], idx[start:start + _GP_CHUNK])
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
        chol = _batched_cholesky(kxx, s)
        r = (self._e[idx] - m0).unsqueeze(-1)  # residuals from the pessimistic prior mean
        alpha = torch.cholesky_solve(r, chol)  # (b, K, 1)
        mean = m0 + (kq * alpha.squeeze(-1)).sum(-1)
        v = torch.linalg.solve_triangular(chol, kq.unsqueeze(-1), upper=False)
        var = (s - (v * v).sum((-2, -1))).clamp_min(0.0)  # round-off can push it just below 0 next to data
        return mean, var


def _batched_cholesky(kxx: torch.Tensor, outputscale: float) -> torch.Tensor:
    """Cholesky factors of (b, K, K) SPD matrices, adding escalating jitter only to the ones that fail.

    With noise >= gpytorch's floor a failure needs near-duplicate neighbours and a tiny noise/outputscale ratio;
    jittering just those keeps every other query's answer exact.
    """
    chol, info = torch.linalg.cholesky_ex(kxx)
    jitter = 1e-10 * outputscale
    for _ in range(_JITTER_TRIES):
        bad = info > 0
        if not bool(bad.any()):
            return chol
        eye = torch.eye(kxx.shape[-1], dtype=kxx.dtype)
        fixed, info_bad = torch.linalg.cholesky_ex(kxx[bad] + jitter * eye)
        chol[bad] = fixed
        info = info.clone()
        info[bad] = info_bad
        jitter *= 10.0
    if bool((info > 0).any()):
        raise torch.linalg.LinAlgError("kernel matrix not positive definite even with jitter; is noise too small?")
    return chol


class ExactGPCritic:
    """A global exact GP critic: one gpytorch ExactGP on a seeded subsample of at most ``n_max`` points.

    The baseline the local GP is compared with: same kernel (ARD RBF on normalized inputs), hyperparameters
    fitted by :func:`fit_hyperparameters` on the same subsample the GP is then conditioned on, and the same
    pessimistic constant prior mean ``mean_far`` (see :class:`LocalGP`) rather than the fitted constant, so
    both critics mean the same thing far from the data.
    """

    def __init__(self, x_train: np.ndarray, e_train: np.ndarray, n_max: int, seed: int, iters: int = 100,
                 lr: float = 0.1, far_quantile: float = _DEFAULT_FAR_QUANTILE, fast_pred_var: bool = False):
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
        self.hyper, self.scaler, idx = _fit(x_train, e_train, n_max, seed, iters, lr, None, far_quantile)
        x = _as_matrix(x_train, "x_train")
        e = _as_targets(e_train, len(x))
        self.dim = x.shape[1]
        self.n_train = len(idx)
        self._fast_pred_var = fast_pred_var
        xs = torch.from_numpy(self.scaler.apply(x[idx]))
        ys = torch.from_numpy(e[idx])
        self._model = _fixed_model(xs, ys, self.hyper)  # the gpytorch reference (``predict_gpytorch``)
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
        q = torch.from_numpy(self.scaler.apply(_check_queries(queries, self.dim)))
        if len(q) == 0:
            return np.empty(0), np.empty(0)
        means, variances = [], []
        with torch.no_grad():
            for start in range(0, len(q), _GP_CHUNK):
                cross = self._rbf(q[start:start + _GP_CHUNK] / self._ls, self._x)  # (b, n)
                means.append(self.hyper.mean_far + cross @ self._alpha)
                v = torch.linalg.solve_triangular(self._chol, cross.T, upper=False)
                variances.append((self.hyper.outputscale - (v * v).sum(0)).clamp_min(0.0))
        return torch.cat(means).numpy(), torch.cat(variances).numpy()

    def predict_gpytorch(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same posterior through gpytorch (the reference ``predict`` is tested against)."""
        q = torch.from_numpy(self.scaler.apply(_check_queries(queries, self.dim)))
        if len(q) == 0:
            return np.empty(0), np.empty(0)
        means, variances = [], []
        # Cholesky for the train-train solve (exact, deterministic) instead of CG beyond 800 points.
        with (torch.no_grad(), gpytorch.settings.max_cholesky_size(self.n_train + 1),
              gpytorch.settings.fast_pred_var(self._fast_pred_var)):
            for start in range(0, len(q), _GP_CHUNK):
                post = self._model(q[start:start + _GP_CHUNK])
                means.append(post.mean)
                variances.append(post.variance)
        return torch.cat(means).numpy(), torch.cat(variances).numpy()

    def predict_mean(self, queries: np.ndarray) -> np.ndarray:
        """Posterior mean error at each query, (B,) float64."""
        return self.predict(queries)[0]


def reference_local_gp_predict(x_train: np.ndarray, e_train: np.ndarray, query: np.ndarray, k: int,
                               hyper: GPHyper, scaler: InputScaler) -> tuple[float, float]:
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
    x = _as_matrix(x_train, "x_train")
    e = _as_targets(e_train, len(x))
    q = _check_queries(query, x.shape[1])
    if q.shape[0] != 1:
        raise ValueError(f"reference_local_gp_predict takes one query, got {q.shape[0]}")
    xn, qn = scaler.apply(x), scaler.apply(q)
    nearest = np.argsort(((xn - qn) ** 2).sum(axis=1), kind="stable")[:k]
    model = _fixed_model(torch.from_numpy(xn[nearest]), torch.from_numpy(e[nearest]), hyper)
    with torch.no_grad(), gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(k + 1):
        post = model(torch.from_numpy(qn))
        return float(post.mean[0]), float(post.variance[0])
