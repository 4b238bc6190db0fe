"""Speed of the local GP critic (``tox -e bench``): batched LocalGP.predict against a naive per-query gpytorch GP."""

import time

import numpy as np
import pytest

from bench_critic.critics.gp_model import GPHyper
from bench_critic.critics.local_gp import LocalGP, reference_local_gp_predict
from bench_critic.standardize import Standardizer

K = 20
REFERENCE_QUERIES = 5
_CACHE: dict = {}


pytestmark = [pytest.mark.benchmark, pytest.mark.usefixtures("one_torch_thread")]


def _setup(dim, n):
    """Training data, a LocalGP on it, and 1024 queries; built once per (dim, n) (building is not timed)."""
    if (dim, n) not in _CACHE:
        rng = np.random.default_rng(0)
        x = rng.normal(size=(n, dim))
        e = 5.0 + np.sin(x[:, 0]) + 0.1 * rng.normal(size=n)
        scaler = Standardizer.fit(x)
        # Fixed hyperparameters: speed does not depend on their values, and fitting them is not what is timed.
        hyper = GPHyper(np.full(dim, np.sqrt(dim)), 1.0, 0.01, float(np.quantile(e, 0.9)))
        t = time.perf_counter()
        gp = LocalGP(x, e, K, hyper, scaler)
        build = time.perf_counter() - t
        queries = x[rng.choice(n, 1024, replace=False)] + 0.05 * rng.normal(size=(1024, dim))
        _CACHE[dim, n] = dict(x=x, e=e, scaler=scaler, hyper=hyper, gp=gp, queries=queries, build_s=build)
    return _CACHE[dim, n]


def _reference_seconds_per_query(dim, n):
    """Seconds per query of reference_local_gp_predict (brute-force search + a fresh gpytorch ExactGP)."""
    s = _setup(dim, n)
    if "reference_s" not in s:
        args = (s["x"], s["e"])
        reference_local_gp_predict(*args, s["queries"][0], K, s["hyper"], s["scaler"])  # gpytorch's first-call cost
        t = time.perf_counter()
        for q in s["queries"][1:1 + REFERENCE_QUERIES]:
            reference_local_gp_predict(*args, q, K, s["hyper"], s["scaler"])
        s["reference_s"] = (time.perf_counter() - t) / REFERENCE_QUERIES
    return s["reference_s"]


# 400k (the paper's largest training set) costs ~30 s more in all, mostly the 87-D brute-force batches.
@pytest.mark.parametrize("n", [100_000, 400_000])
@pytest.mark.parametrize("dim", [7, 87])
@pytest.mark.parametrize("batch", [1, 1024])
def test_local_gp_queries_per_second(benchmark, batch, dim, n):
    s = _setup(dim, n)
    gp, queries = s["gp"], s["queries"][:batch]
    inner = 32 if batch == 1 else 1  # calls per timing, so single queries are timed over many calls
    rechecks_before = gp.brute_rechecks

    def predict():
        for _ in range(inner):
            gp.predict(queries)

    rounds = 10 if batch == 1 else 3
    benchmark.pedantic(predict, rounds=rounds, iterations=1, warmup_rounds=1)
    ours = benchmark.stats.stats.median / inner / batch
    ref = _reference_seconds_per_query(dim, n)
    rechecks = (gp.brute_rechecks - rechecks_before) / ((rounds + 1) * inner * batch)
    benchmark.extra_info.update(dim=dim, n_train=n, k=K, batch=batch, neighbour_index=gp.neighbour_index,
                                queries_per_s=round(1 / ours, 1), reference_queries_per_s=round(1 / ref, 2),
                                speedup_vs_reference=round(ref / ours, 1), build_s=round(s["build_s"], 3),
                                brute_recheck_fraction=rechecks)
    print(f"\nD={dim:>2} N={n:>7,} K={K} batch {batch:>4} ({gp.neighbour_index:>6}): LocalGP {1 / ours:>9,.0f} q/s, "
          f"reference {1 / ref:>6.1f} q/s, speedup x{ref / ours:,.0f} (index built in {s['build_s']:.2f} s, "
          f"float64 rechecks {rechecks:.3f})")


@pytest.mark.parametrize("n_max", [500, 1000, 2000, 4000])
def test_exact_gp_fit_seconds_by_subsample_size(benchmark, n_max):
    """How the exact GP's cost grows with its subsample (O(n^3) Cholesky per marginal-likelihood step)."""
    from bench_critic.critics.exact_gp import ExactGPCritic

    rng = np.random.default_rng(0)
    x = rng.normal(size=(n_max, 87))
    e = np.abs(np.sin(x[:, :7].sum(axis=1))) + 0.1 * rng.random(n_max)
    times = []

    def fit():
        t = time.perf_counter()
        critic = ExactGPCritic(x, e, n_max, seed=0, iters=20)
        times.append(time.perf_counter() - t)
        return critic

    critic = benchmark.pedantic(fit, rounds=1, iterations=1)
    t = time.perf_counter()
    critic.predict(x[:1024])
    predict_s = time.perf_counter() - t
    per_iter = times[-1] / 20
    benchmark.extra_info.update(n=n_max, seconds_per_adam_step=round(per_iter, 3), predict_1024_s=round(predict_s, 3))
    print(f"\nexact GP, {n_max} points, 87-D: {per_iter:.3f} s per marginal-likelihood step "
          f"({100 * per_iter:.0f} s for the default 100 steps), predict 1024 queries {predict_s:.2f} s")
