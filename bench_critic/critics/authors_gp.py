"""The critic as the authors' public code runs it (``H-CRITIC-A``): the history critic of their own settings.

Read in ``avishais/t42_autonomous_system``, ``nn_node/src/nn_run.py`` (``GetCritic``, commit c5a5cc8): the query
(state, action, n, the n_h past actions) -- raw, not standardized -- finds its K = 3 nearest training points
(a Euclidean k-d tree over the raw inputs); a scikit-learn ``GaussianProcessRegressor`` with the kernel
``RBF(length_scale=1.0, length_scale_bounds=(0.1, 10.0))`` is fitted on those three points (zero prior mean,
targets not normalized, ``alpha`` = 1e-10, the length scale by maximum marginal likelihood), and its posterior mean
is the predicted error.

Here the same computation, batched over queries: the three raw Euclidean neighbours of each query, the log
marginal likelihood of the unit-amplitude isotropic RBF at ``GRID`` length scales log-spaced over the same bounds,
and the posterior mean at the best of them. scikit-learn instead runs L-BFGS-B from 1.0, which reaches the same
optimum where the likelihood has one, and may stop at a local one where it has several; the grid takes the best
of its points (tests/test_critics.py compares both). What differs from our paper-faithful H-CRITIC
(critics/local_gp.py): raw inputs (positions in mm, loads in N, actions, n and the history in one Euclidean metric),
K = 3 instead of 20, a length scale per query instead of global ARD hyperparameters, and a zero prior mean: far from
its data the predicted error falls to 0, the lowest there is.
"""

from __future__ import annotations

import numpy as np
import torch

from bench_critic.critics.context import CriticContext
from bench_critic.critics.gp_model import GPCritic, as_matrix, as_targets, check_queries
from bench_critic.critics.neighbours import NearestNeighbours
from bench_critic.critics.options import AuthorsOptions

BOUNDS = (0.1, 10.0)  # the authors' length-scale bounds
GRID = 61  # length scales tried per query, log-spaced over BOUNDS (ratio 1.08 between neighbours)
ALPHA = 1e-10  # scikit-learn's default added to the kernel's diagonal
CHUNK = 4096  # queries per batched solve


class AuthorsLocalGP:
    """Per query: an isotropic RBF GP of unit amplitude and zero mean on its K raw nearest neighbours, its length
    scale the grid's maximum of the marginal likelihood. ``predict`` returns (mean, variance)."""

    def __init__(self, x_train: np.ndarray, e_train: np.ndarray, k: int = 3, grid: int = GRID):
        x = as_matrix(x_train, "x_train")
        self.e = as_targets(e_train, len(x))
        self.x = x
        self.k, self.dim = k, x.shape[1]
        self.lengthscales = np.geomspace(*BOUNDS, grid)
        self._nn = NearestNeighbours(torch.from_numpy(x), k)

    def neighbours(self, q: np.ndarray) -> np.ndarray:
        """(B, K) indices of each raw query's nearest training rows."""
        return self._nn.search(np.ascontiguousarray(q, dtype=np.float64)).numpy()

    def predict(self, queries) -> tuple[np.ndarray, np.ndarray]:
        q = check_queries(queries, self.dim)
        mean, var = np.empty(len(q)), np.empty(len(q))
        for start in range(0, len(q), CHUNK):
            block = q[start:start + CHUNK]
            m, v, _ = self._posterior(block, self.neighbours(block))
            mean[start:start + CHUNK], var[start:start + CHUNK] = m, v
        return mean, var

    def chosen_lengthscales(self, queries) -> np.ndarray:
        """The length scale each query's GP was conditioned with (for tests and diagnostics)."""
        q = check_queries(queries, self.dim)
        return self._posterior(q, self.neighbours(q))[2]

    def _posterior(self, q: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xn, y = self.x[idx], self.e[idx]  # (B, K, D), (B, K)
        d2 = ((xn[:, :, None, :] - xn[:, None, :, :]) ** 2).sum(-1)  # (B, K, K)
        dq2 = ((xn - q[:, None, :]) ** 2).sum(-1)  # (B, K)
        inv2l2 = 0.5 / self.lengthscales**2  # (L,)
        eye = np.eye(self.k)
        kmat = np.exp(-d2[:, None] * inv2l2[None, :, None, None]) + ALPHA * eye  # (B, L, K, K)
        yl = np.broadcast_to(y[:, None, :, None], (*kmat.shape[:2], self.k, 1))
        sol = np.linalg.solve(kmat, yl)[..., 0]  # (B, L, K): K^-1 y
        sign, logdet = np.linalg.slogdet(kmat)
        logml = -0.5 * (y[:, None, :] * sol).sum(-1) - 0.5 * logdet - 0.5 * self.k * np.log(2 * np.pi)
        logml = np.where(sign > 0, logml, -np.inf)
        best = np.argmax(logml, axis=1)  # the first of equal maxima: the shortest length scale
        rows = np.arange(len(q))
        kq = np.exp(-dq2 * inv2l2[best][:, None])  # (B, K)
        mean = (kq * sol[rows, best]).sum(-1)
        v = np.linalg.solve(kmat[rows, best], kq[..., None])[..., 0]
        var = np.maximum(1.0 - (kq * v).sum(-1), 0.0)
        return mean, var, self.lengthscales[best]


def build_authors(ctx: CriticContext, options: AuthorsOptions) -> GPCritic:
    """H-CRITIC-A: the authors' local GP on (x, u, n) and the n_h past actions, with ``options.k`` neighbours."""
    x = ctx.samples.queries(True)
    target = "future+history" if options.target == "paper" else "future"
    return GPCritic(AuthorsLocalGP(x, ctx.samples.target(target), options.k), True, target)
