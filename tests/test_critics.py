import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from bench_critic.critics.algorithm1 import TARGETS, generate
from bench_critic.critics.config import CriticsConfig
from bench_critic.critics.context import CriticContext, make_critic
from bench_critic.critics.registry import CRITICS, Critic
from bench_critic.models.config import ModelsConfig
from bench_critic.models.fitting import transition_model
from bench_critic.reports.intervals import MIN_INTERVAL_EPISODES
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS
from test_cli_collect import bench_critic

CFG = CriticsConfig(samples=1500, hyper_subsample=300, exact_gp_points=300, k=20)


@pytest.fixture(scope="module")
def split_samples(quick_data, quick_model):
    ds, _, _, held_out = quick_data
    train_eps, test_eps = held_out[: int(0.75 * len(held_out))], held_out[int(0.75 * len(held_out)):]
    train = generate(quick_model, ds.subset(train_eps), 1500, (1, 20), 40, np.random.default_rng(1))
    test = generate(quick_model, ds.subset(test_eps), 400, (1, 20), 40, np.random.default_rng(2))
    return train, test


@pytest.fixture(scope="module")
def context(split_samples, quick_model):
    def no_ensemble():
        raise AssertionError("not needed here")

    return CriticContext(split_samples[0], CFG, 0, quick_model, no_ensemble, 6)


@pytest.fixture(scope="module")
def full_context(split_samples, quick_model, quick_data, tmp_path_factory):
    """The context with a real (small) ensemble, for the critics that need one."""
    ds, key, model_eps, _ = quick_data
    cfg = ModelsConfig.model_validate({"ensemble": {"members": 2}, "transition": {"train": {"max_epochs": 20}}})

    def ensemble():
        return transition_model(ds, key, model_eps, cfg, 0, "ensemble", tmp_path_factory.mktemp("ensemble"))

    return CriticContext(split_samples[0], CFG, 0, quick_model, ensemble, 6)


@pytest.mark.parametrize("name", CRITICS.names())
def test_every_registered_critic_keeps_its_contract(name, full_context, split_samples):
    """Built by its name, it answers a batch of its own query layout with one finite prediction per query, the
    same twice, and ranks the model's held-out future error better than chance."""
    critic = make_critic(name, full_context)
    assert isinstance(critic, Critic) and critic.target in TARGETS
    test = split_samples[1]
    queries = test.queries(critic.with_history)
    assert queries.shape[1] == (87 if critic.with_history else 7)
    predicted = critic.predict(queries)
    assert predicted.shape == (len(queries),) and np.isfinite(predicted).all()
    np.testing.assert_array_equal(predicted, critic.predict(queries))
    assert spearmanr(predicted, test.error_future).statistic > 0.1


def test_the_authors_critic_is_their_scikit_learn_gp_on_three_raw_neighbours():
    """H-CRITIC-A's per-query GP (critics/authors_gp.py) against what the authors' code runs: scikit-learn's
    GaussianProcessRegressor with RBF(1.0, (0.1, 10)) fitted on the query's 3 nearest raw training points."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF

    from bench_critic.critics.authors_gp import BOUNDS, AuthorsLocalGP

    rng = np.random.default_rng(0)
    x = rng.normal(size=(2000, 9)) * [5, 5, 1, 1, 1, 1, 10, 1, 1]  # raw scales: mm, N, actions, steps
    e = np.abs(0.1 * x[:, 0] + 0.3 * rng.normal(size=len(x)))
    gp = AuthorsLocalGP(x, e, k=3)
    q = x[:150] + 0.5 * rng.normal(size=(150, 9))
    mean, var = gp.predict(q)
    chosen, idx = gp.chosen_lengthscales(q), gp.neighbours(q)
    assert np.all((var >= 0) & (var <= 1)) and np.all((chosen >= BOUNDS[0]) & (chosen <= BOUNDS[1]))
    raw = np.linalg.norm(x[None, :, :] - q[:, None, :], axis=2)
    np.testing.assert_array_equal(np.sort(idx, axis=1), np.sort(np.argsort(raw, axis=1)[:, :3], axis=1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for i in range(len(q)):
            o, t = x[idx[i]], e[idx[i]]
            at = GaussianProcessRegressor(kernel=RBF(chosen[i], "fixed"), optimizer=None).fit(o, t)
            m, s = at.predict(q[i:i + 1], return_std=True)
            assert m[0] == pytest.approx(mean[i], abs=1e-9) and s[0] ** 2 == pytest.approx(var[i], abs=1e-9)
            # scikit-learn's optimizer (L-BFGS-B from 1.0) finds no length scale the grid is much worse than
            theirs = GaussianProcessRegressor(kernel=RBF(1.0, BOUNDS)).fit(o, t)
            assert at.log_marginal_likelihood_value_ >= theirs.log_marginal_likelihood_value_ - 0.05
    # Zero prior mean, as theirs: far from every training point the predicted error falls to 0.
    far = gp.predict(np.full((1, 9), 1e3))[0]
    assert abs(far[0]) < 1e-6


@pytest.fixture(scope="module")
def h_critic(context):
    return make_critic("H-CRITIC", context)


def test_h_critic_predictions_track_the_actual_error_on_held_out_samples(h_critic, context, split_samples):
    _, test = split_samples
    predicted = h_critic.predict(test.queries(True))
    rho = spearmanr(predicted, test.targets(True)).statistic
    assert rho > 0.2
    # CRITIC (7-D) ranks its own target too
    critic = make_critic("CRITIC", context)
    assert spearmanr(critic.predict(test.queries(False)), test.targets(False)).statistic > 0.2


def test_predicted_error_grows_with_the_number_of_steps(context, split_samples):
    critic = make_critic("CRITIC", context)
    _, test = split_samples
    short, long = test.queries(False).copy(), test.queries(False).copy()
    short[:, 6], long[:, 6] = 2, 18
    assert critic.predict(long).mean() > critic.predict(short).mean()


def test_mc_dropout_baseline_spread_is_positive_and_seeded(context, split_samples):
    critic = make_critic("MC-DROPOUT", context)
    q = split_samples[1].queries(False)[:50]
    a, b = critic.predict(q), critic.predict(q)
    assert np.all(a > 0) and np.array_equal(a, b)


def test_bad_queries_are_refused(h_critic):
    with pytest.raises(ValueError, match="wrong dimension"):
        h_critic.predict(np.zeros((2, 7)))
    bad = np.zeros((2, 87))
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        h_critic.predict(bad)


def test_unknown_critic_names_the_valid_ones(context):
    with pytest.raises(ValueError, match="expected one of CRITIC, H-CRITIC"):
        make_critic("H_CRITIC", context)


def test_critic_sweep_quick_end_to_end(tmp_path, quick_cache, quick_data):
    # The suite's quick data (the same data key): the session's cache holds them, so the run collects nothing.
    res = bench_critic("run", str(SCENARIOS / "critic_data_sweep.yaml"), "--profile", "quick", "--workers", "2",
                       "--no-progress", "--cache-dir", str(quick_cache), "--out", "run", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    table = read_table(tmp_path / "run" / "critic_sweep")
    # 2 fractions x 2 seeds x 3 study critics + the other registered critics in the calibration cell, 6 metrics
    # each, and the K sweep of the local-GP critics (3 metrics per K)
    ks = len(json.loads((tmp_path / "run" / "manifest.json").read_text())["resolved"]["critic_sweep"]["k_values"])
    local = [e.name for e in CRITICS.entries() if e.module == "bench_critic.critics.local_gp"]
    # ... and, in the calibration cell, each critic's two Spearman intervals over held-out episodes (2 values each)
    # and the number of those episodes
    assert len(table) == (2 * 2 * 3 + len(CRITICS.names()) - 3) * 6 + len(local) * ks * 3 + len(CRITICS.names()) * 5
    intervals = table["metric"].str.endswith(("_ci_low", "_ci_high"))
    assert not table[~intervals]["value"].isna().any()
    full = table[(table["fraction"] == 1.0) & (table["seed"] == 0)].pivot_table(index="critic", columns="metric",
                                                                                 values="value", dropna=False)
    held_out = int(full["held_out_episodes"].iloc[0])
    report = (tmp_path / "run" / "report.md").read_text()
    assert f"The held-out samples come from {held_out} episodes" in report
    for metric in ("spearman_future", "spearman_own_target"):
        low, high = full[f"{metric}_ci_low"], full[f"{metric}_ci_high"]
        if held_out >= MIN_INTERVAL_EPISODES:  # each interval holds its estimate, inside [-1, 1]
            assert ((-1 <= low) & (low <= full[metric]) & (full[metric] <= high) & (high <= 1)).all()
            assert ((high - low) > 0).all()
        else:  # too few trajectories to bound anything: no interval, and the report says why
            assert low.isna().all() and high.isna().all() and "no interval is given" in report
    assert "| H-CRITIC | 3 |" in (tmp_path / "run" / "report.md").read_text()
    calibration = read_table(tmp_path / "run" / "calibration")
    assert list(calibration["critic"]) == list(CRITICS.names())  # every registered critic, in registration order
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["critic_samples"] == {"train": 1500, "test": 375}
    assert (tmp_path / "run" / "fig3.png").read_bytes()[:4] == b"\x89PNG"
