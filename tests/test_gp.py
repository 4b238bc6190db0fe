"""The GP critics: batched local GP against gpytorch, recovery of a smooth error, pessimism off the data."""

import numpy as np
import pytest
import torch

from bench_critic.critics.exact_gp import ExactGPCritic
from bench_critic.critics.gp_model import GPHyper, fit_hyperparameters
from bench_critic.critics.local_gp import LocalGP, reference_local_gp_predict
from bench_critic.standardize import Standardizer

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _error(x):
    """A smooth, positive 'rollout error' of the query, depending on a few of its columns."""
    return 3.0 + np.sin(1.5 * x[:, 0]) + 0.5 * x[:, 1] ** 2 + 0.3 * x[:, 2]


def _data(seed, n, dim, noise=0.05):
    rng = np.random.default_rng(seed)
    # Columns on different scales, so the Standardizer matters.
    x = rng.uniform(-2.0, 2.0, size=(n, dim)) * np.linspace(0.5, 20.0, dim) + np.arange(dim)
    x_unit = (x - np.arange(dim)) / np.linspace(0.5, 20.0, dim)
    return x, _error(x_unit) + noise * rng.normal(size=n), x_unit


def _hand_hyper(dim, e, seed=0):
    rng = np.random.default_rng(seed)
    return GPHyper(np.sqrt(dim) * rng.uniform(0.3, 1.0, dim), 0.8, 0.01, float(np.quantile(e, 0.9)))


def _queries(x, seed, n=20):
    """Half next to training points, half anywhere in the data's box."""
    rng = np.random.default_rng(seed)
    near = x[rng.choice(len(x), n // 2, replace=False)] + 0.01 * x.std(axis=0) * rng.normal(size=(n // 2, x.shape[1]))
    anywhere = rng.uniform(x.min(axis=0), x.max(axis=0), size=(n - n // 2, x.shape[1]))
    return np.concatenate([near, anywhere])


@pytest.mark.parametrize("dim, index, hyper_kind", [(7, "kdtree", "fitted"), (7, "kdtree", "hand"),
                                                     (87, "brute", "hand")])
def test_local_gp_equals_gpytorch_reference(dim, index, hyper_kind):
    x, e, _ = _data(0, 400, dim)
    scaler = Standardizer.fit(x)
    if hyper_kind == "fitted":
        hyper = fit_hyperparameters(x, e, n_subsample=150, seed=0, iters=30, scaler=scaler)
    else:
        hyper = _hand_hyper(dim, e)
    k = 15
    gp = LocalGP(x, e, k, hyper, scaler)  # "auto"
    assert gp.neighbour_index == index
    q = _queries(x, 1)
    mean, var = gp.predict(q)
    ref = np.array([reference_local_gp_predict(x, e, row, k, hyper, scaler) for row in q])
    np.testing.assert_allclose(mean, ref[:, 0], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(var, ref[:, 1], rtol=1e-4, atol=1e-4)
    # Same neighbours as an explicit numpy search (the reference's), nearest first.
    d2 = ((scaler.apply(x)[None] - scaler.apply(q)[:, None]) ** 2).sum(-1)
    np.testing.assert_array_equal(gp.neighbours(q), np.argsort(d2, axis=1, kind="stable")[:, :k])
    # The queries exercise both regimes: near-data variance well below the prior's, and some far larger.
    assert var[:10].max() < 0.5 * hyper.outputscale
    assert var.max() > 2 * var[:10].max()


@pytest.mark.parametrize("dim", [7, 87])
def test_kdtree_and_brute_force_agree(dim):
    x, e, _ = _data(1, 600, dim)
    scaler = Standardizer.fit(x)
    hyper = _hand_hyper(dim, e)
    tree = LocalGP(x, e, 10, hyper, scaler, neighbour_index="kdtree")
    brute = LocalGP(x, e, 10, hyper, scaler, neighbour_index="brute")
    q = _queries(x, 2, n=50)
    np.testing.assert_array_equal(tree.neighbours(q), brute.neighbours(q))
    for a, b in zip(tree.predict(q), brute.predict(q), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
    assert brute.brute_rechecks == 0  # spread-out data: the float32 screen is certified every time


def test_brute_force_stays_exact_where_float32_cannot_tell_points_apart():
    rng = np.random.default_rng(12)
    cluster = 3.0 + 1e-6 * rng.normal(size=(200, 87))  # 1e-6 apart, on a scale of ~1: below float32's resolution
    x = np.concatenate([rng.normal(size=(300, 87)), cluster])
    e = rng.uniform(1, 2, size=len(x))
    scaler = Standardizer.fit(x)
    hyper = _hand_hyper(87, e)
    brute = LocalGP(x, e, 10, hyper, scaler, neighbour_index="brute")
    tree = LocalGP(x, e, 10, hyper, scaler, neighbour_index="kdtree")
    q = cluster[:5] + 1e-7 * rng.normal(size=(5, 87))
    np.testing.assert_array_equal(brute.neighbours(q), tree.neighbours(q))
    assert brute.brute_rechecks == 5  # every one of them fell back to the float64 search


def test_local_gp_recovers_a_smooth_function():
    x, e, _ = _data(2, 3000, 7)
    x_test, _, x_test_unit = _data(3, 300, 7)
    truth = _error(x_test_unit)
    scaler = Standardizer.fit(x)
    hyper = fit_hyperparameters(x, e, n_subsample=300, seed=0, iters=60, scaler=scaler)
    gp = LocalGP(x, e, 30, hyper, scaler)
    mae = np.abs(gp.predict_mean(x_test) - truth).mean()
    baseline = np.abs(e.mean() - truth).mean()
    assert mae < 0.25 * baseline, (mae, baseline)


def test_far_from_data_the_prediction_is_pessimistic():
    x, e, _ = _data(4, 500, 7)
    scaler = Standardizer.fit(x)
    hyper = fit_hyperparameters(x, e, n_subsample=200, seed=0, iters=40, scaler=scaler)
    assert hyper.mean_far == pytest.approx(np.quantile(e, 0.9))
    assert hyper.mean_far > np.median(e)  # pessimistic: a zero-mean GP would predict 0 out there
    gp = LocalGP(x, e, 20, hyper, scaler)
    far = x.mean(axis=0) + np.array([10.0, 100.0, 1000.0])[:, None] * x.std(axis=0)  # 10, 100, 1000 std away
    near = x[:5]
    m_far, v_far = gp.predict(far)
    m_near, v_near = gp.predict(near)
    np.testing.assert_allclose(m_far, hyper.mean_far, rtol=1e-6)
    np.testing.assert_allclose(v_far, hyper.outputscale, rtol=1e-6)
    assert v_near.max() < 0.2 * v_far.min()
    np.testing.assert_allclose(m_near, e[:5], atol=0.5)  # near data, the data wins over the prior


def test_batched_equals_one_by_one_and_edge_shapes():
    x, e, _ = _data(5, 300, 7)
    scaler = Standardizer.fit(x)
    gp = LocalGP(x, e, 8, _hand_hyper(7, e), scaler)
    q = _queries(x, 6, n=12)
    mean, var = gp.predict(q)
    singles = np.array([[a[0] for a in gp.predict(row)] for row in q])  # (D,) queries are single queries
    np.testing.assert_allclose(mean, singles[:, 0], rtol=1e-12)
    np.testing.assert_allclose(var, singles[:, 1], rtol=1e-9, atol=1e-15)
    m0, v0 = gp.predict(np.empty((0, 7)))
    assert m0.shape == v0.shape == (0,)
    one = LocalGP(x, e, 1, _hand_hyper(7, e), scaler)
    assert one.neighbours(q).shape == (12, 1)


def test_exact_gp_critic_fits_and_is_deterministic():
    x, e, _ = _data(7, 800, 7)
    x_test, _, x_test_unit = _data(8, 200, 7)
    truth = _error(x_test_unit)
    critic = ExactGPCritic(x, e, n_max=300, seed=3, iters=50)
    assert critic.n_train == 300
    mean, var = critic.predict(x_test)
    assert mean.shape == var.shape == (200,)
    assert np.all(var >= 0)
    assert np.abs(mean - truth).mean() < 0.25 * np.abs(e.mean() - truth).mean()
    again = ExactGPCritic(x, e, n_max=300, seed=3, iters=50)
    assert again.hyper == critic.hyper
    for a, b in zip(again.predict(x_test), (mean, var), strict=True):
        np.testing.assert_array_equal(a, b)
    # Same pessimistic prior as the local GP far from the data.
    far_mean, _ = critic.predict(x.mean(axis=0) + 1000 * x.std(axis=0))
    assert far_mean[0] == pytest.approx(critic.hyper.mean_far, rel=1e-6)
    # The cached-Cholesky posterior is gpytorch's exact posterior (mean and latent variance).
    ref_mean, ref_var = critic.predict_gpytorch(x_test)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(var, ref_var, rtol=1e-4, atol=1e-8)


def test_fit_hyperparameters_is_deterministic_and_scale_free():
    x, e, _ = _data(9, 500, 7)
    torch.manual_seed(123)
    state = torch.get_rng_state()
    a = fit_hyperparameters(x, e, n_subsample=150, seed=5, iters=30)
    assert torch.equal(torch.get_rng_state(), state)  # the fit forks torch's RNG instead of reseeding it
    b = fit_hyperparameters(x, e, n_subsample=150, seed=5, iters=30)
    c = fit_hyperparameters(x, e, n_subsample=150, seed=6, iters=30)
    assert a == b
    assert not np.allclose(a.lengthscales, c.lengthscales)
    assert a.lengthscales.shape == (7,)
    # Standardized targets: errors in other units give the same lengthscales and rescaled variances.
    m = fit_hyperparameters(x, 1000.0 * e, n_subsample=150, seed=5, iters=30)
    np.testing.assert_allclose(m.lengthscales, a.lengthscales, rtol=1e-6)
    assert m.outputscale == pytest.approx(1e6 * a.outputscale, rel=1e-6)
    assert m.noise == pytest.approx(1e6 * a.noise, rel=1e-6)
    assert m.mean_far == pytest.approx(1000.0 * a.mean_far, rel=1e-12)


def test_bad_queries_are_refused():
    x, e, _ = _data(10, 200, 7)
    scaler = Standardizer.fit(x)
    gp = LocalGP(x, e, 5, _hand_hyper(7, e), scaler)
    critic = ExactGPCritic(x, e, n_max=50, seed=0, iters=5)
    good = x[:3]
    for predict in (gp.predict, critic.predict):
        with pytest.raises(ValueError, match="expected 7, got 8"):
            predict(np.zeros((3, 8)))
        with pytest.raises(ValueError, match="expected 7, got 87"):
            predict(np.zeros(87))
        for bad in (np.nan, np.inf):
            q = good.copy()
            q[1, 4] = bad
            with pytest.raises(ValueError, match="NaN or inf"):
                predict(q)
    with pytest.raises(ValueError, match="one query"):
        reference_local_gp_predict(x, e, good, 5, gp.hyper, scaler)


def test_bad_construction_is_refused():
    x, e, _ = _data(11, 50, 7)
    scaler = Standardizer.fit(x)
    hyper = _hand_hyper(7, e)
    with pytest.raises(ValueError, match="k must be in"):
        LocalGP(x, e, 51, hyper, scaler)
    with pytest.raises(ValueError, match="dimensions disagree"):
        LocalGP(x, e, 5, _hand_hyper(6, e), scaler)
    with pytest.raises(ValueError, match="neighbour_index"):
        LocalGP(x, e, 5, hyper, scaler, neighbour_index="ball")
    with pytest.raises(ValueError, match="noise"):
        GPHyper(np.ones(7), 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="lengthscales"):
        GPHyper(-np.ones(7), 1.0, 0.1, 1.0)


def test_input_scaler():
    x = np.column_stack([np.arange(10.0), np.full(10, 4.0)])
    s = Standardizer.fit(x)
    z = s.apply(x)
    np.testing.assert_allclose(z[:, 0].mean(), 0.0, atol=1e-12)
    np.testing.assert_allclose(z[:, 0].std(), 1.0)
    np.testing.assert_array_equal(s.std[1], 1.0)  # constant column: scale 1, not a division by zero
    np.testing.assert_array_equal(z[:, 1], 0.0)


@pytest.mark.parametrize("dim", [7, 87])
def test_neighbours_in_the_kernel_metric_equal_a_brute_force_search_in_that_metric(dim):
    """metric="kernel": the K nearest in standardized inputs divided by the lengthscales (the points the kernel
    weighs most) -- not the standardized-Euclidean ones once lengthscales differ between columns."""
    x, e, _ = _data(3, 500, dim)
    scaler = Standardizer.fit(x)
    rng = np.random.default_rng(0)
    hyper = GPHyper(rng.uniform(0.3, 30.0, dim), 1.0, 0.01, float(np.quantile(e, 0.9)))
    k, q = 12, _queries(x, 4)
    gp = LocalGP(x, e, k, hyper, scaler, metric="kernel")
    ls = hyper.lengthscales
    d2 = (((scaler.apply(x)[None] - scaler.apply(q)[:, None]) / ls) ** 2).sum(-1)
    np.testing.assert_array_equal(gp.neighbours(q), np.argsort(d2, axis=1, kind="stable")[:, :k])
    plain = LocalGP(x, e, k, hyper, scaler).neighbours(q)
    assert (plain != gp.neighbours(q)).any()  # the metric matters here
    # The prediction is the GP on those neighbours: the slow reference with them, query by query.
    mean, _ = gp.predict(q[:5])
    for j in range(5):
        idx = gp.neighbours(q[j:j + 1])[0]
        ref = reference_local_gp_predict(x[idx], e[idx], q[j], k, hyper, scaler)
        assert mean[j] == pytest.approx(ref[0], abs=1e-4)


def test_blockwise_lengthscales_give_each_block_an_equal_share_of_the_distance():
    from bench_critic.critics.gp_model import blockwise_lengthscales

    ls = blockwise_lengthscales([7, 80])
    assert ls.shape == (87,)
    # Standardized columns: each adds E[(a - b)^2] = 2 per column, divided by its lengthscale squared.
    share = [2 * 7 / ls[0] ** 2, 2 * 80 / ls[-1] ** 2]
    assert share[0] == pytest.approx(share[1]) and sum(share) == pytest.approx(2.0)
    np.testing.assert_allclose(blockwise_lengthscales([87]), np.full(87, np.sqrt(87)))
