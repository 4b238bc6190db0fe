"""What every GP critic shares: input scaling, the hyperparameters and their marginal-likelihood fit, the gpytorch
model, input checks, the batched Cholesky, and the critic wrapper the registry hands out.

The critics themselves: :mod:`bench_critic.critics.local_gp` (the paper's local GP: CRITIC, H-CRITIC) and
:mod:`bench_critic.critics.exact_gp` (EXACT-GP); their neighbour search is :mod:`bench_critic.critics.neighbours`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gpytorch
import numpy as np
import torch

from bench_critic.standardize import Standardizer

GP_CHUNK = 1024  # queries per batched Cholesky: (1024, K, D) gathers stay small even at K=50, D=87
_JITTER_TRIES = 4  # jitter escalations (x10 each, from 1e-10 * outputscale) before a Cholesky failure is an error
FAR_QUANTILE = 0.9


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


class ExactGPModel(gpytorch.models.ExactGP):
    """ConstantMean + ScaleKernel(RBFKernel(ARD)): the one GP model every function here builds."""

    def __init__(self, x: torch.Tensor, y: torch.Tensor, likelihood: gpytorch.likelihoods.GaussianLikelihood):
        super().__init__(x, y, likelihood)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=x.shape[-1]))

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def as_matrix(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"{name} must be 2-D (N, D), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return x


def as_targets(e: np.ndarray, n: int) -> np.ndarray:
    e = np.asarray(e, dtype=np.float64).reshape(-1)
    if e.shape[0] != n:
        raise ValueError(f"expected {n} error targets (one per input row), got {e.shape[0]}")
    if not np.all(np.isfinite(e)):
        raise ValueError("error targets contain NaN or inf")
    return e


def check_queries(queries: np.ndarray, dim: int) -> np.ndarray:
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


def subsample(n: int, n_subsample: int, seed: int) -> np.ndarray:
    """Sorted row indices of a seeded random subsample (all rows when ``n_subsample >= n``)."""
    if n_subsample < 2:
        raise ValueError(f"n_subsample must be at least 2, got {n_subsample}")
    if n_subsample >= n:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=n_subsample, replace=False))


def set_hyper(model: ExactGPModel, hyper: GPHyper) -> None:
    """Load ``hyper`` into a model (in its constrained parametrization); the mean constant becomes mean_far."""
    dtype = torch.float64
    model.covar_module.base_kernel.lengthscale = torch.tensor(hyper.lengthscales, dtype=dtype).reshape(1, -1)
    model.covar_module.outputscale = torch.tensor(hyper.outputscale, dtype=dtype)
    model.mean_module.constant = torch.tensor(hyper.mean_far, dtype=dtype)
    model.likelihood.noise = torch.tensor([hyper.noise], dtype=dtype)


def fixed_model(x: torch.Tensor, y: torch.Tensor, hyper: GPHyper) -> ExactGPModel:
    """An eval-mode ExactGP on (x, y) with ``hyper`` loaded.

    Its noise constraint is loosened from gpytorch's default (>= 1e-4) because ``hyper.noise`` is in target
    units and may legitimately be smaller than 1e-4 (errors with a small spread).
    """
    likelihood = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=gpytorch.constraints.GreaterThan(1e-12))
    model = ExactGPModel(x, y, likelihood).double()
    set_hyper(model, hyper)
    model.eval()
    likelihood.eval()
    return model


def fit_hyperparameters(x: np.ndarray, e: np.ndarray, n_subsample: int, seed: int, iters: int = 100,
                        lr: float = 0.1, scaler: Standardizer | None = None,
                        far_quantile: float = FAR_QUANTILE, init_lengthscales: np.ndarray | None = None) -> GPHyper:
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
      ``init_lengthscales`` replaces that start (:func:`blockwise_lengthscales`: each input block weighs the
      same in the initial distance).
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
    hyper, _, _ = fit_on_subsample(x, e, n_subsample, seed, iters, lr, scaler, far_quantile, init_lengthscales)
    return hyper


def blockwise_lengthscales(blocks: list[int]) -> np.ndarray:
    """Initial lengthscales under which each block of standardized columns adds the same expected squared
    distance: sqrt(B x D_b) for block b of D_b columns (B blocks). One block gives the uniform sqrt(D).

    H-CRITIC's 87 columns are (x, u, n) and 80 past actions: uniform lengthscales let the history carry
    80/87 of every distance, so its nearest neighbours barely agree in position; block-wise they share it."""
    return np.concatenate([np.full(d, np.sqrt(len(blocks) * d)) for d in blocks])


def fit_on_subsample(x: np.ndarray, e: np.ndarray, n_subsample: int, seed: int, iters: int, lr: float,
                     scaler: Standardizer | None, far_quantile: float,
                     init_lengthscales: np.ndarray | None = None) -> tuple[GPHyper, Standardizer, np.ndarray]:
    """:func:`fit_hyperparameters`, also returning the scaler and the subsample's row indices."""
    x = as_matrix(x, "x")
    e = as_targets(e, len(x))
    if iters < 1:
        raise ValueError(f"iters must be at least 1, got {iters}")
    if not 0.0 <= far_quantile <= 1.0:
        raise ValueError(f"far_quantile must be in [0, 1], got {far_quantile}")
    scaler = Standardizer.fit(x) if scaler is None else scaler
    if scaler.dim != x.shape[1]:
        raise ValueError(f"scaler has dimension {scaler.dim}, inputs have {x.shape[1]}")
    idx = subsample(len(x), n_subsample, seed)
    xs = torch.from_numpy(scaler.apply(x[idx]))
    e_sub = e[idx]
    e_mean, e_std = float(e_sub.mean()), float(e_sub.std())
    e_std = e_std if e_std > 1e-12 else 1.0
    ys = torch.from_numpy((e_sub - e_mean) / e_std)
    dim = x.shape[1]

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        likelihood = gpytorch.likelihoods.GaussianLikelihood()
        model = ExactGPModel(xs, ys, likelihood).double()
        init = np.full(dim, math.sqrt(dim)) if init_lengthscales is None else np.asarray(init_lengthscales, float)
        if init.shape != (dim,) or not np.all(init > 0):
            raise ValueError(f"init_lengthscales must be {dim} positive values, got shape {init.shape}")
        model.covar_module.base_kernel.lengthscale = torch.from_numpy(init.copy()).reshape(1, dim)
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


def batched_cholesky(kxx: torch.Tensor, outputscale: float) -> torch.Tensor:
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


class GPCritic:
    """A GP (local or exact) as a critic: ``predict`` returns its posterior mean error; ``with_history`` says
    whether its queries carry the n_h past actions (H-CRITIC, EXACT-GP) or not (CRITIC)."""

    def __init__(self, gp, with_history: bool, target: str | None = None):
        self.gp = gp
        self.with_history = with_history
        self.target = target or ("future+history" if with_history else "future")

    def predict(self, queries) -> np.ndarray:
        return self.gp.predict(queries)[0]

    def predict_with_variance(self, queries) -> tuple[np.ndarray, np.ndarray]:
        return self.gp.predict(queries)
