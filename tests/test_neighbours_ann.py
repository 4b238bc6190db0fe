"""The approximate neighbour index (faiss HNSW, issue 22): its recall against exact search on history-like 87-D
queries, the exact indexes unchanged, the local GP's predictions with it, and the option that selects it."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from bench_critic.critics.algorithm1 import CriticSamples
from bench_critic.critics.config import CriticsConfig
from bench_critic.critics.context import CriticContext, make_critic
from bench_critic.critics.gp_model import GPHyper
from bench_critic.critics.local_gp import LocalGP
from bench_critic.critics.neighbours import NearestNeighbours
from bench_critic.critics.options import HNSWOptions, LocalGPOptions, RepairedOptions
from bench_critic.scenario import ScenarioError, load_scenario
from bench_critic.standardize import Standardizer

from conftest import SCENARIOS

pytestmark = pytest.mark.usefixtures("one_torch_thread")

K = 20  # critics.k's default
N_HISTORY = 40


def history_like_samples(n: int, seed: int, windows_per_episode: int = 100, episode_steps: int = 500,
                         mean_hold: float = 15.0) -> CriticSamples:
    """Synthetic H-CRITIC training samples with the structure of Algorithm 1's: windows of episodes whose actions
    (uniform in [-1, 1]^2) are held for a geometric number of steps (mean ``mean_hold``: ~2 changes in a 40-step
    history, as in the default profile's data), the state a drifting function of the actions, the history the 40
    actions before the window (zero before the episode's start). Such queries lie near a low-dimensional set, as
    the real ones do; Gaussian 87-D points would be the worst case for any approximate index."""
    rng = np.random.default_rng(seed)
    n_eps = max(1, -(-n // windows_per_episode))
    change = rng.random((n_eps, episode_steps)) < 1.0 / mean_hold
    segment = np.cumsum(change, axis=1)
    values = rng.uniform(-1.0, 1.0, size=(n_eps, episode_steps + 1, 2))
    actions = np.take_along_axis(values, segment[:, :, None], axis=1)  # (E, T, 2), piecewise constant
    position = 0.5 * np.cumsum(actions, axis=1) + rng.normal(scale=5.0, size=(n_eps, 1, 2))
    loads = 0.1 * np.abs(position) + rng.normal(scale=0.3, size=position.shape)
    states = np.concatenate([position, loads], axis=2)
    ep = rng.integers(0, n_eps, n)
    start = rng.integers(0, episode_steps - 20, n)
    steps = rng.integers(1, 21, n)
    t = start[:, None] - N_HISTORY + np.arange(N_HISTORY)
    history = actions[ep[:, None], np.clip(t, 0, None)]
    history[t < 0] = 0.0
    changes_history = (np.abs(np.diff(history, axis=1)).sum(-1) > 0).sum(1)
    action = actions[ep, start]
    state = states[ep, start]
    error_future = 1.0 + 0.1 * steps * np.abs(action).sum(1) + 0.05 * np.abs(state[:, 0]) + 0.1 * rng.random(n)
    error_history = 0.5 + 0.3 * changes_history + 0.1 * rng.random(n)
    return CriticSamples(state=state, action=action, steps=steps, history=history, error_future=error_future,
                         error_history=error_history, episode=ep, start=start,
                         changes_future=np.zeros(n, dtype=np.int64), changes_history=changes_history)


def history_like_queries(n: int, seed: int) -> np.ndarray:
    """(n, 87) H-CRITIC queries of :func:`history_like_samples`."""
    return history_like_samples(n, seed).queries(True)


def recall_at_k(xn: np.ndarray, qn: np.ndarray, found: np.ndarray, exact: np.ndarray) -> float:
    """Fraction of the returned neighbours that are among the K nearest: those no farther than the exact K-th
    (so a tie at the K-th distance, e.g. a duplicated training point, counts as found)."""
    kth = ((xn[exact[:, -1]] - qn) ** 2).sum(1)
    d = ((xn[found] - qn[:, None, :]) ** 2).sum(-1)
    return float(np.mean(d <= kth[:, None] * (1 + 1e-12)))


@pytest.fixture(scope="module")
def data():
    x = history_like_queries(20_000, seed=0)
    queries = history_like_queries(400, seed=1)  # other episodes: held-out windows, as a planner's queries are
    scaler = Standardizer.fit(x)
    xn = np.ascontiguousarray(scaler.apply(x))
    qn = np.ascontiguousarray(scaler.apply(queries))
    noise = 0.05 * np.random.default_rng(2).random(len(x))
    e = 1.0 + np.abs(np.sin(xn[:, 0])) + 0.3 * (np.abs(xn[:, 7:]).sum(1) > 40) + noise
    return x, e, queries, scaler, xn, qn


@pytest.fixture(scope="module")
def exact(data):
    _, _, _, _, xn, qn = data
    return NearestNeighbours(torch.from_numpy(xn), K, "brute").search(qn).numpy()


@pytest.fixture(scope="module")
def hnsw(data):
    return NearestNeighbours(torch.from_numpy(data[4]), K, "hnsw")


def test_hnsw_recall_at_k_is_at_least_095_at_the_default_settings(data, exact, hnsw):
    _, _, _, _, xn, qn = data
    found = hnsw.search(qn).numpy()
    assert found.shape == (len(qn), K) and hnsw.index == "hnsw" and hnsw.hnsw == HNSWOptions()
    assert recall_at_k(xn, qn, found, exact) >= 0.95
    assert all(len(set(row)) == K for row in found)  # K distinct points
    d = ((xn[found] - qn[:, None, :]) ** 2).sum(-1)
    assert np.all(np.diff(d, axis=1) >= 0)  # re-ranked by exact distance, nearest first


def test_more_search_candidates_raise_the_recall(data, exact):
    _, _, _, _, xn, qn = data
    sparse = NearestNeighbours(torch.from_numpy(xn), K, "hnsw", HNSWOptions(m=8, ef_construction=16))
    recall = []
    for ef in (K, 400):
        sparse.set_ef_search(ef)
        recall.append(recall_at_k(xn, qn, sparse.search(qn).numpy(), exact))
    assert recall[0] < recall[1] and recall[1] >= 0.95 and sparse.hnsw.ef_search == 400
    with pytest.raises(ValueError, match=r"ef_search must be at least k \(20\), got 10"):
        sparse.set_ef_search(10)
    with pytest.raises(ValueError, match="ef_search is a setting of the 'hnsw' neighbour index, not of 'brute'"):
        NearestNeighbours(torch.from_numpy(xn[:100]), K).set_ef_search(64)


def test_the_hnsw_graph_is_a_function_of_the_points_settings_and_seed(data, hnsw):
    _, _, _, _, xn, qn = data
    again = NearestNeighbours(torch.from_numpy(xn), K, "hnsw", seed=0)
    np.testing.assert_array_equal(again.search(qn).numpy(), hnsw.search(qn).numpy())
    torch.set_num_threads(2)  # the searches' thread count does not change what they find
    try:
        np.testing.assert_array_equal(again.search(qn).numpy(), hnsw.search(qn).numpy())
    finally:
        torch.set_num_threads(1)


def test_the_exact_indexes_agree_on_every_neighbour_list(data, exact):
    _, _, _, _, xn, qn = data
    # Windows repeat (an episode's window drawn twice): equal distances, which the tree and the matmul order
    # differently, so the lists are compared as sets on distinct points.
    x = torch.from_numpy(np.unique(xn[:5000], axis=0))
    lists = {index: NearestNeighbours(x, K, index).search(qn[:100]).numpy() for index in ("auto", "brute", "kdtree")}
    np.testing.assert_array_equal(lists["auto"], lists["brute"])
    np.testing.assert_array_equal(np.sort(lists["kdtree"], axis=1), np.sort(lists["brute"], axis=1))
    assert NearestNeighbours(x, K).index == "brute"  # 87-D: "auto" is the certified brute force


def _hyper(dim: int, e: np.ndarray) -> GPHyper:
    return GPHyper(np.full(dim, np.sqrt(dim)), float(np.var(e)), 0.01, float(np.quantile(e, 0.9)))


def test_the_local_gp_default_is_the_exact_search_unchanged(data):
    x, e, queries, scaler, _, _ = data
    hyper = _hyper(x.shape[1], e)
    default = LocalGP(x, e, K, hyper, scaler)
    explicit = LocalGP(x, e, K, hyper, scaler, neighbour_index="brute")
    assert default.neighbour_index == "brute"
    np.testing.assert_array_equal(default.neighbours(queries), explicit.neighbours(queries))
    for a, b in zip(default.predict(queries), explicit.predict(queries), strict=True):
        np.testing.assert_array_equal(a, b)


def test_hnsw_predictions_stay_close_to_the_exact_ones(data):
    x, e, queries, scaler, _, _ = data
    hyper = _hyper(x.shape[1], e)
    exact = LocalGP(x, e, K, hyper, scaler)
    approx = LocalGP(x, e, K, hyper, scaler, neighbour_index="hnsw")
    assert approx.neighbour_index == "hnsw"
    (m0, v0), (m1, v1) = exact.predict(queries), approx.predict(queries)
    same = (exact.neighbours(queries) == approx.neighbours(queries)).all(axis=1)
    np.testing.assert_allclose(m1[same], m0[same], rtol=0, atol=1e-12)  # the same neighbours: the same posterior
    # A missed neighbour swaps in one a little farther: the mean moves by a small part of the targets' spread
    # (measured: the same lists for most queries, a mean difference of 0.02 of the spread, the largest 0.6).
    assert same.mean() >= 0.5
    diff = np.abs(m1 - m0) / np.std(e)
    assert np.mean(diff) <= 0.05 and np.quantile(diff, 0.9) <= 0.1
    assert np.mean(np.abs(v1 - v0)) <= 0.05 * hyper.outputscale


def test_the_kernel_metric_takes_the_approximate_index_too(data):
    x, e, queries, scaler, _, _ = data
    gp = LocalGP(x, e, K, _hyper(x.shape[1], e), scaler, metric="kernel", neighbour_index="hnsw")
    assert gp.neighbours(queries).shape == (len(queries), K)


def test_the_library_missing_names_the_extra_to_install(data, monkeypatch):
    monkeypatch.setitem(sys.modules, "faiss", None)  # what `import faiss` meets where faiss-cpu is not installed
    with pytest.raises(ImportError, match=r"faiss-cpu.*pip install 'bench-critic\[ann\]'"):
        NearestNeighbours(torch.from_numpy(data[4][:100]), K, "hnsw")
    assert NearestNeighbours(torch.from_numpy(data[4][:100]), K).index == "brute"  # exact search needs no faiss


def test_an_unknown_index_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="neighbour_index must be one of 'auto', 'kdtree', 'brute', 'hnsw', got 'ann'"):
        NearestNeighbours(torch.zeros((30, 3), dtype=torch.float64), 5, "ann")


# ------------------------------------------------------------------ the option, from a scenario
HORSESHOE = SCENARIOS / "horseshoe.yaml"


def _with(options: dict, **critics):
    return load_scenario(HORSESHOE, "quick", overrides={"critics": {"options": options, **critics}})


def test_the_option_defaults_are_left_out_of_the_resolved_form_and_hash():
    # A critic's options as written before the option existed resolve (and hash) as they did then.
    assert LocalGPOptions(name="H-CRITIC").model_dump() == {
        "name": "H-CRITIC", "neighbours": "standardized", "init": "uniform", "target": "paper"}
    assert set(RepairedOptions(name="H-CRITIC-R").model_dump()) == {"name", "neighbours", "init", "target"}
    kernel = _with({"H-CRITIC": {"neighbours": "kernel"}})
    assert kernel.model_dump(mode="json")["critics"]["options"] == {
        "H-CRITIC": {"name": "H-CRITIC", "neighbours": "kernel", "init": "uniform", "target": "paper"}}
    assert _with({"H-CRITIC": {"neighbours": "kernel", "neighbour_index": "auto"}}).digest() == kernel.digest()
    approx = _with({"H-CRITIC": {"neighbours": "kernel", "neighbour_index": "hnsw", "hnsw": {"ef_search": 96}}})
    assert approx.digest() != kernel.digest()
    dumped = approx.model_dump(mode="json")
    assert dumped["critics"]["options"]["H-CRITIC"]["hnsw"] == {"m": 32, "ef_construction": 40, "ef_search": 96}
    assert type(approx).model_validate(dumped).digest() == approx.digest()


@pytest.mark.parametrize("options, critics, message", [
    ({"H-CRITIC": {"neighbour_index": "annoy"}}, {},
     "critics.options.H-CRITIC.neighbour_index: Input should be 'auto', 'kdtree', 'brute' or 'hnsw' (got 'annoy')"),
    ({"H-CRITIC": {"hnsw": {"m": 16}}}, {},
     "critics.options.H-CRITIC.hnsw: settings of the 'hnsw' neighbour index, but neighbour_index is 'auto'"),
    ({"H-CRITIC": {"neighbour_index": "hnsw", "hnsw": {"m": 2}}}, {},
     "critics.options.H-CRITIC.hnsw.m: Input should be greater than or equal to 4"),
    ({"H-CRITIC": {"neighbour_index": "hnsw", "hnsw": {"ef_search": 0}}}, {},
     "critics.options.H-CRITIC.hnsw.ef_search: Input should be greater"),
    ({"H-CRITIC": {"neighbour_index": "hnsw", "hnsw": {"efsearch": 64}}}, {},
     "critics.options.H-CRITIC.hnsw.efsearch: unknown field"),
    ({"H-CRITIC-R": {"neighbour_index": "hnsw", "hnsw": {"ef_search": 30}}}, {"k": 40},
     "critics.options.H-CRITIC-R.hnsw.ef_search: must be at least k (40) (the neighbours it returns), got 30"),
])
def test_bad_neighbour_index_settings_are_refused_with_the_field_and_what_was_expected(options, critics, message):
    with pytest.raises(ScenarioError) as err:
        _with(options, **critics)
    assert "horseshoe.yaml" in str(err.value) and message in str(err.value), str(err.value)


def test_hnsw_settings_are_validated_from_python_too():
    with pytest.raises(ValidationError, match="ef_construction"):
        HNSWOptions(ef_construction=4)
    with pytest.raises(ValidationError, match="neighbour_index"):
        LocalGPOptions(name="H-CRITIC", hnsw=HNSWOptions())


def test_a_scenario_s_option_reaches_the_built_critic():
    samples = history_like_samples(3000, seed=3)
    config = CriticsConfig(hyper_subsample=100, options={"H-CRITIC": {"neighbour_index": "hnsw", "hnsw": {"m": 16}}})
    ctx = CriticContext(samples, config, seed=0, model=None, ensemble=lambda: None, mc_passes=1)
    critic = make_critic("H-CRITIC", ctx)
    assert critic.gp.neighbour_index == "hnsw" and critic.gp.index.hnsw.m == 16
    assert make_critic("CRITIC", ctx).gp.neighbour_index == "kdtree"  # another critic keeps its exact default
    assert critic.predict(samples.queries(True)[:50]).shape == (50,)
