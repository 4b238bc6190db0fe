import numpy as np
import pytest
import torch

from bench_critic.data.store import take_fraction
from bench_critic.models.classifier import FailureClassifier, roc_auc
from bench_critic.models.evaluate import (
    baseline_predictions,
    one_step_rmse,
    regular_transitions,
    rollout_position_rmse,
    rollout_windows,
)
from bench_critic.models.fitting import failure_classifier, transition_model
from bench_critic.models.nets import fold, mlp
from bench_critic.models.transition import ModelFileError, TransitionModel
from bench_critic.seeding import generator
from bench_critic.standardize import Standardizer


@pytest.fixture(scope="module")
def data(quick_data):
    return quick_data


@pytest.fixture(scope="module")
def single(quick_model):
    return quick_model


def _models(sc):
    from bench_critic.models.config import ModelsConfig

    return ModelsConfig()


def test_folding_the_standardization_changes_nothing():
    torch.manual_seed(0)
    net = mlp(6, 4, 16, 2, 0.0).eval()
    x = torch.randn(50, 6) * 7 + 3
    xs, ys = Standardizer.fit(x), Standardizer(torch.randn(4), torch.rand(4) + 0.5)
    expected = net(xs.apply(x)) * ys.std + ys.mean
    torch.testing.assert_close(fold(net, xs, ys)(x), expected, rtol=1e-5, atol=1e-5)


def _position_and_load_rmse(pred, truth):
    r = one_step_rmse(pred, truth)
    return np.hypot(r[0], r[1]), np.hypot(r[2], r[3])


def test_one_step_error_beats_predicting_no_change(data, single):
    ds, _, _, held_out = data
    tr = regular_transitions(ds.subset(held_out))
    pos, load = _position_and_load_rmse(single.predict(tr.states, tr.actions), tr.next_states)
    base_pos, base_load = _position_and_load_rmse(baseline_predictions(tr)["zero-change"], tr.next_states)
    # On held-out episodes of the smooth (padded) hand the learned model clearly beats standing still, in
    # position and in load (the learnability goal is <= 0.5 at the default size; the quick
    # profile trains on ~25 short episodes).
    assert pos < 0.6 * base_pos
    assert load < 0.6 * base_load


def test_constant_velocity_is_a_strong_predictor_the_4d_state_cannot_use(data, single):
    """The smooth hand moves quasi-statically, so repeating the last step predicts well; the paper's 4-D
    state (position, loads) carries no velocity, so the model cannot match it. Recorded, not hidden."""
    ds, _, _, held_out = data
    tr = regular_transitions(ds.subset(held_out))
    pos, _ = _position_and_load_rmse(single.predict(tr.states, tr.actions), tr.next_states)
    cv_pos, _ = _position_and_load_rmse(baseline_predictions(tr)["constant-velocity"], tr.next_states)
    zero_pos, _ = _position_and_load_rmse(baseline_predictions(tr)["zero-change"], tr.next_states)
    assert cv_pos < pos < zero_pos


def test_open_loop_error_accumulates_with_the_horizon(data, single):
    ds, _, _, held_out = data
    w = rollout_windows(ds.subset(held_out), 40, 200, np.random.default_rng(0))
    err = rollout_position_rmse(single.rollout(w.starts, w.actions), w.truth)
    assert err[0] < 1e-4 and err.shape == (41,)  # starts exactly where the episode was (float32)
    assert err[40] > err[5] > 0  # error grows along the rollout
    assert np.isfinite(err).all()


def test_more_data_does_not_make_the_model_worse(data, quick_scenario, tmp_path):
    ds, key, model_eps, held_out = data
    cfg = _models(quick_scenario)
    tr = regular_transitions(ds.subset(held_out))
    errs = {}
    for frac in (0.25, 1.0):
        eps = take_fraction(model_eps, frac, 0, "sweep")
        m = transition_model(ds, key, eps, cfg, 0, "single", tmp_path)
        errs[frac] = one_step_rmse(m.predict(tr.states, tr.actions), tr.next_states)[:2].mean()
    assert errs[1.0] <= errs[0.25] * 1.1


def test_same_seed_same_weights_and_save_load_round_trip(data, quick_scenario, tmp_path, single):
    ds, key, model_eps, _ = data
    again = transition_model(ds, key, model_eps, _models(quick_scenario), 0, "single", None)
    for p, q in zip(single.nets[0].parameters(), again.nets[0].parameters(), strict=True):
        assert torch.equal(p, q)
    single.save(tmp_path / "m")
    loaded = TransitionModel.load(tmp_path / "m")
    s, a, _ = ds.arrays()
    assert np.array_equal(loaded.predict(s[:500], a[:500]), single.predict(s[:500], a[:500]))


def test_a_corrupted_weights_file_is_refused_clearly(single, tmp_path):
    single.save(tmp_path / "m")
    weights = tmp_path / "m" / "weights.pt"
    raw = bytearray(weights.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    weights.write_bytes(bytes(raw))
    with pytest.raises(ModelFileError, match="weights.pt: checksum mismatch"):
        TransitionModel.load(tmp_path / "m")
    (tmp_path / "m" / "weights.pt").unlink()
    with pytest.raises(ModelFileError, match="missing"):
        TransitionModel.load(tmp_path / "m")


def test_the_cache_refits_a_corrupt_model(data, quick_scenario, tmp_path, single):
    ds, key, model_eps, _ = data
    first = transition_model(ds, key, model_eps, _models(quick_scenario), 0, "single", tmp_path)
    [weights] = list(tmp_path.rglob("weights.pt"))
    weights.write_bytes(b"not a torch file")
    again = transition_model(ds, key, model_eps, _models(quick_scenario), 0, "single", tmp_path)
    s, a, _ = ds.arrays()
    assert np.array_equal(first.predict(s[:100], a[:100]), again.predict(s[:100], a[:100]))


def test_ensemble_spread_is_larger_far_from_the_data(data, quick_scenario, tmp_path):
    ds, key, model_eps, held_out = data
    ens = transition_model(ds, key, model_eps, _models(quick_scenario), 0, "ensemble", tmp_path)
    tr = regular_transitions(ds.subset(held_out))
    near_s, near_a = tr.states[:500], tr.actions[:500]
    far_s = near_s.copy()
    far_s[:, 0] += 60.0  # 60 mm beside the workspace
    far_s[:, 2:] += 25.0  # loads far above anything seen
    spread = lambda s, a: ens.predict_members(s, a).std(axis=0)[:, :2].mean()  # noqa: E731
    assert spread(far_s, near_a) > 3 * spread(near_s, near_a)
    # MC-dropout gives a spread too, and it is seeded
    runs = ens.mc_rollout(near_s[:20], np.repeat(near_a[:20, None], 10, axis=1), passes=8, seed=3)
    assert runs.shape == (8, 20, 11, 4) and runs[:, :, -1].std(axis=0).mean() > 0
    assert np.array_equal(runs, ens.mc_rollout(near_s[:20], np.repeat(near_a[:20, None], 10, axis=1), 8, 3))


def test_failure_classifier_ranks_failures_above_regular_transitions(data, quick_scenario, tmp_path):
    ds, key, model_eps, held_out = data
    clf = failure_classifier(ds, key, model_eps, _models(quick_scenario), 0, tmp_path)
    test = ds.subset(held_out)
    s, a, _ = test.arrays()
    labels = test.table["fail_label"].to_numpy()
    auc = roc_auc(clf.prob(s, a), labels)
    # Chance is 0.5. Over classifiers of 12 training seeds (a far larger change than another CPU's rounding) the
    # held-out AUC was 0.74-0.97 (78 failures among 11,493 transitions): 0.65 holds on any machine's weights.
    assert auc > 0.65
    loaded = FailureClassifier.load(next(p.parent for p in tmp_path.rglob("model.json")))
    assert np.array_equal(loaded.prob(s[:50], a[:50]), clf.prob(s[:50], a[:50]))


@pytest.mark.parametrize("states, actions, match", [
    (np.zeros((3, 3)), np.zeros((3, 2)), "states must have shape"),
    (np.zeros((3, 4)), np.zeros((2, 2)), "actions must have shape"),
    (np.full((3, 4), np.nan), np.zeros((3, 2)), "finite"),
    (np.zeros((3, 4)), np.full((3, 2), 1.5), r"\[-1, 1\]"),
])
def test_bad_inputs_are_refused(single, states, actions, match):
    with pytest.raises(ValueError, match=match):
        single.predict(states, actions)


def test_roc_auc_matches_its_definition():
    rng = generator(0, "test")
    scores, labels = rng.normal(size=200), rng.random(200) < 0.3
    pairs = [(s_p > s_n) + 0.5 * (s_p == s_n) for s_p in scores[labels] for s_n in scores[~labels]]
    assert roc_auc(scores, labels) == pytest.approx(np.mean(pairs))
