"""Speed of the local GP's neighbour search (``tox -e bench``; issue 22): this machine's GEMM rate, the exact
search's share of it, and the approximate HNSW index's queries/s and recall@K against exact search.

Queries are H-CRITIC-like (87-D: state, action, n, 40 past actions), synthetic and seeded: ``history`` is the
structure of Algorithm 1's windows (tests/test_neighbours_ann.py: held actions, so the points lie near a
low-dimensional set, as the real ones do) -- the figures to read; ``gaussian`` is i.i.d. normal 87-D points,
the worst case for any approximate index (no structure to exploit), for contrast. Building an index is not
timed by pytest-benchmark; it is measured once and reported in ``extra_info`` (``build_s``), with the index's
memory (``index_mb``). Run: ``pytest tests/bench/test_bench_neighbours.py --benchmark-only -p no:cacheprovider -s``.
"""

import os
import time

import numpy as np
import pytest
import torch
from test_neighbours_ann import K, history_like_queries, recall_at_k

from bench_critic.critics.gp_model import GPHyper
from bench_critic.critics.local_gp import LocalGP
from bench_critic.critics.options import HNSWOptions
from bench_critic.standardize import Standardizer

from conftest import median_seconds

pytestmark = pytest.mark.benchmark

BATCH = 1024
DIM = 87
THREADS = sorted({1, os.cpu_count() or 1})  # one thread, and the machine's default (all cores)
_CACHE: dict = {}
_GEMM: dict = {}  # (dtype, threads) -> GFLOP/s of the square GEMM, for the exact search's share


@pytest.fixture
def threads(request):
    """torch's (and so the searches') thread count for one benchmark, restored after."""
    before = torch.get_num_threads()
    torch.set_num_threads(request.param)
    yield request.param
    torch.set_num_threads(before)


# ------------------------------------------------------------------ GEMM rate
@pytest.mark.parametrize("threads", THREADS, indirect=True)
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_gemm_gflops(benchmark, dtype, threads):
    """torch matmul GFLOP/s: a square 2048^3 GEMM (the machine's rate), and the exact search's own screen --
    (rows, 87) x (87, 400k) with the rows the brute force takes per chunk (2^23 / N = 20): skinny, it streams the
    whole float32 training matrix once per 20 queries and is bound by memory, not by arithmetic."""
    gen = torch.Generator().manual_seed(0)
    dt = getattr(torch, dtype)
    a, b = (torch.randn(2048, 2048, generator=gen, dtype=dt) for _ in range(2))
    torch.mm(a, b)  # warm-up: thread pool, kernel choice
    benchmark.pedantic(torch.mm, args=(a, b), rounds=5, iterations=1, warmup_rounds=1)
    square = 2 * 2048**3 / benchmark.stats.stats.median / 1e9
    rows, n = (1 << 23) // 400_000, 400_000
    q, x = torch.randn(rows, DIM, generator=gen, dtype=dt), torch.randn(n, DIM, generator=gen, dtype=dt)
    screen = 2 * rows * DIM * n / median_seconds(lambda: torch.mm(q, x.T), 5) / 1e9
    _GEMM[dtype, threads] = square
    benchmark.extra_info.update(dtype=dtype, threads=threads, square_gflops=round(square, 1),
                                screen_shape=f"({rows}, {DIM}) x ({DIM}, {n})", screen_gflops=round(screen, 1))
    print(f"\n{dtype} {threads} thread(s): square GEMM {square:.1f} GFLOP/s, search-shaped screen GEMM "
          f"{screen:.1f} GFLOP/s")


# ------------------------------------------------------------------ exact and approximate search
def _data(kind: str, n: int) -> dict:
    """n training points and BATCH held-out queries of ``kind``, standardized, with exact LocalGP and neighbours."""
    if (kind, n) not in _CACHE:
        if kind == "history":
            x, queries = history_like_queries(n, seed=0), history_like_queries(BATCH, seed=1)
        else:
            rng = np.random.default_rng(0)
            x, queries = rng.normal(size=(n, DIM)), rng.normal(size=(BATCH, DIM))
        scaler = Standardizer.fit(x)
        e = 1.0 + np.abs(np.sin(scaler.apply(x)[:, 0]))
        # Fixed hyperparameters: speed does not depend on their values, and fitting them is not what is timed.
        hyper = GPHyper(np.full(DIM, np.sqrt(DIM)), 1.0, 0.01, float(np.quantile(e, 0.9)))
        exact = LocalGP(x, e, K, hyper, scaler)
        qn = np.ascontiguousarray(scaler.apply(queries))
        _CACHE[kind, n] = dict(x=x, e=e, scaler=scaler, hyper=hyper, exact=exact, queries=queries, qn=qn,
                               xn=np.ascontiguousarray(scaler.apply(x)), truth=exact.index.search(qn).numpy())
    return _CACHE[kind, n]


def _hnsw(kind: str, n: int, options: HNSWOptions) -> tuple[LocalGP, float]:
    """A LocalGP on the HNSW index searching with ``options`` (the graph built once per data set, M and
    efConstruction), and the graph's build time."""
    key = (kind, n, options.m, options.ef_construction)
    if key not in _CACHE:
        s = _data(kind, n)
        t = time.perf_counter()
        gp = LocalGP(s["x"], s["e"], K, s["hyper"], s["scaler"], neighbour_index="hnsw", hnsw=options)
        _CACHE[key] = gp, time.perf_counter() - t
    gp, build_s = _CACHE[key]
    gp.index.set_ef_search(options.ef_search)
    return gp, build_s


@pytest.mark.parametrize("threads", THREADS, indirect=True)
@pytest.mark.parametrize("kind", ["history", "gaussian"])
def test_exact_search_queries_per_second_and_share_of_gemm(benchmark, kind, threads):
    """The exact (certified float32 brute force) search at batch 1,024 with 400k points: queries/s of the search
    alone and of the whole LocalGP.predict, and the search's share of the square float32 GEMM rate (FLOP per
    query: the screen's 2 N D; its re-rank, top-k and float64 rechecks are not counted)."""
    s = _data(kind, 400_000)
    gp, qn = s["exact"], s["qn"]
    rechecks = gp.brute_rechecks
    benchmark.pedantic(gp.index.search, args=(qn,), rounds=3, iterations=1, warmup_rounds=1)
    recheck_fraction = (gp.brute_rechecks - rechecks) / (4 * BATCH)
    search_qps = BATCH / benchmark.stats.stats.median
    predict_qps = BATCH / median_seconds(lambda: gp.predict(s["queries"]), 3)
    flop = 2 * 400_000 * DIM
    gemm = _GEMM.get(("float32", threads))
    share = search_qps * flop / (gemm * 1e9) if gemm else None
    benchmark.extra_info.update(data=kind, threads=threads, n_train=400_000, dim=DIM, k=K, batch=BATCH,
                                search_queries_per_s=round(search_qps, 1), predict_queries_per_s=round(predict_qps, 1),
                                mflop_per_query=round(flop / 1e6, 1), gemm_float32_gflops=gemm and round(gemm, 1),
                                share_of_gemm=share and round(share, 3), brute_recheck_fraction=recheck_fraction)
    print(f"\nexact {kind}, {threads} thread(s), N=400,000 (float64 rechecks {recheck_fraction:.3f}): search "
          f"{search_qps:,.0f} q/s, LocalGP.predict {predict_qps:,.0f} q/s; {search_qps * flop / 1e9:.1f} GFLOP/s = "
          + (f"{100 * share:.1f} % of the float32 GEMM's {gemm:.1f}" if gemm else "(run the GEMM benchmark first)"))


def _approximate(benchmark, kind: str, n: int, threads: int, options: HNSWOptions) -> None:
    s = _data(kind, n)
    gp, build_s = _hnsw(kind, n, options)
    benchmark.pedantic(gp.index.search, args=(s["qn"],), rounds=3, iterations=1, warmup_rounds=1)
    search_qps = BATCH / benchmark.stats.stats.median
    predict_qps = BATCH / median_seconds(lambda: gp.predict(s["queries"]), 3)
    recall = recall_at_k(s["xn"], s["qn"], gp.index.search(s["qn"]).numpy(), s["truth"])
    mb = gp.index.index_bytes / 2**20
    benchmark.extra_info.update(data=kind, threads=threads, n_train=n, dim=DIM, k=K, batch=BATCH,
                                m=options.m, ef_construction=options.ef_construction, ef_search=options.ef_search,
                                search_queries_per_s=round(search_qps, 1), predict_queries_per_s=round(predict_qps, 1),
                                recall_at_k=round(recall, 4),
                                build_s=round(build_s, 1), build_threads=1, index_mb=round(mb, 1),
                                fallbacks=gp.index.hnsw_fallbacks)
    print(f"\nhnsw {kind}, {threads} thread(s), N={n:,}, M={options.m} efC={options.ef_construction} "
          f"ef={options.ef_search}: search {search_qps:,.0f} q/s, LocalGP.predict "
          f"{predict_qps:,.0f} q/s, recall@{K} {recall:.4f}; built in {build_s:.1f} s on one thread, {mb:.0f} MiB")


@pytest.mark.parametrize("threads", THREADS, indirect=True)
@pytest.mark.parametrize("ef_search", [24, 32, 48, 64])  # 48: the default
@pytest.mark.parametrize("kind", ["history", "gaussian"])
def test_hnsw_queries_per_second_and_recall_at_400k(benchmark, kind, ef_search, threads):
    _approximate(benchmark, kind, 400_000, threads, HNSWOptions(ef_search=ef_search))


@pytest.mark.parametrize("threads", THREADS, indirect=True)
def test_hnsw_queries_per_second_and_recall_at_1m(benchmark, threads):
    """One million history-like points at the default settings (the build takes minutes: measured once)."""
    _approximate(benchmark, "history", 1_000_000, threads, HNSWOptions())
