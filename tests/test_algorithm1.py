import numpy as np
import pytest

from bench_critic.critics.algorithm1 import generate, make_queries, reference_sample


@pytest.fixture(scope="module")
def samples(quick_data, quick_model):
    ds, _, _, held_out = quick_data
    return generate(quick_model, ds.subset(held_out), 400, (1, 20), 40, np.random.default_rng(0))


def test_targets_equal_a_slow_reference(quick_data, quick_model, samples):
    ds, _, _, held_out = quick_data
    critic = ds.subset(held_out)
    for i in range(0, 400, 20):
        fut, hist = reference_sample(quick_model, critic, int(samples.episode[i]), int(samples.start[i]),
                                     int(samples.steps[i]), 40)
        assert samples.error_future[i] == pytest.approx(fut, abs=1e-3)
        assert samples.error_history[i] == pytest.approx(hist, abs=1e-3)


def test_queries_carry_state_action_steps_and_history(quick_data, samples):
    ds, _, _, held_out = quick_data
    y7, y87 = samples.queries(False), samples.queries(True)
    assert y7.shape == (400, 7) and y87.shape == (400, 87)
    assert np.array_equal(y87[:, :7], y7)
    assert np.all((samples.steps >= 1) & (samples.steps <= 20))
    # the recorded state and action at (episode, j) are the query's first six entries
    table = ds.subset(held_out).table
    for i in (0, 7, 99):
        row = table[(table["episode"] == samples.episode[i]) & (table["step"] == samples.start[i])].iloc[0]
        assert np.allclose(y7[i, :4], row[["x_mm", "y_mm", "load_left_n", "load_right_n"]].to_numpy(float))
        assert np.allclose(y7[i, 4:6], row[["u_left", "u_right"]].to_numpy(float))
    # zero padding at the episode start: j < n_h leaves the first n_h - j history slots empty
    early = np.flatnonzero(samples.start < 40)
    assert len(early) > 0
    for i in early[:10]:
        pad = 40 - samples.start[i]
        assert np.all(samples.history[i, :pad] == 0)
    assert np.all(samples.error_history[samples.start == 0] < 1e-4)  # no history: nothing to get wrong


def test_targets_combine_future_and_history_for_h_critic(samples):
    assert np.allclose(samples.targets(True), samples.error_future + samples.error_history)
    assert np.array_equal(samples.targets(False), samples.error_future)
    assert np.all(samples.error_future >= 0) and np.all(np.isfinite(samples.error_future))


def test_longer_horizons_have_larger_errors_on_average(samples):
    short = samples.error_future[samples.steps <= 5].mean()
    long = samples.error_future[samples.steps >= 15].mean()
    assert long > 1.5 * short


def test_make_queries_shapes():
    q = make_queries(np.zeros((3, 4)), np.zeros((3, 2)), [1, 2, 3], np.ones((3, 40, 2)))
    assert q.shape == (3, 87) and np.array_equal(q[:, 6], [1, 2, 3])


def test_held_windows_carry_no_action_change_and_keep_the_targets(quick_data, quick_model, samples):
    ds, _, _, held_out = quick_data
    critic = ds.subset(held_out)
    held = generate(quick_model, critic, 300, (1, 20), 40, np.random.default_rng(0), windows="held")
    assert len(held) == 300 and np.all(held.changes_future == 0)
    assert np.mean(samples.changes_future > 0) > 0.1  # the paper's windows do hold changes
    for i in range(0, 300, 30):
        fut, hist = reference_sample(quick_model, critic, int(held.episode[i]), int(held.start[i]),
                                     int(held.steps[i]), 40)
        assert held.error_future[i] == pytest.approx(fut, abs=1e-3)
        assert held.error_history[i] == pytest.approx(hist, abs=1e-3)
    # the paper's windows are the default, drawn exactly as before the option existed
    again = generate(quick_model, critic, 400, (1, 20), 40, np.random.default_rng(0), windows="all")
    assert np.array_equal(again.start, samples.start) and np.array_equal(again.error_future, samples.error_future)
    with pytest.raises(ValueError, match="windows must be one of all, held"):
        generate(quick_model, critic, 10, (1, 20), 40, np.random.default_rng(0), windows="some")


def test_window_errors_of_one_trajectory_equal_the_slow_reference(quick_data, quick_model):
    from bench_critic.critics.algorithm1 import window_errors
    from bench_critic.models.evaluate import regular_transitions

    ds, _, _, held_out = quick_data
    critic = ds.subset(held_out)
    episode = int(critic.episode_ids[0])
    tr = regular_transitions(critic.subset([episode]))
    states, actions = np.vstack([tr.states, tr.next_states[-1:]]), tr.actions
    starts = np.array([0, 3, 17, 45, len(actions) - 12])
    steps = np.array([5, 12, 1, 20, 12])
    future, history = window_errors(quick_model, states, actions, starts, steps, 40)
    for j, n, f, h in zip(starts, steps, future, history, strict=True):
        fut, hist = reference_sample(quick_model, critic, episode, int(j), int(n), 40)
        assert f == pytest.approx(fut, abs=1e-3) and h == pytest.approx(hist, abs=1e-3)
    assert history[0] == pytest.approx(0.0, abs=1e-5)  # no history before the first step
    with pytest.raises(ValueError, match="runs past"):
        window_errors(quick_model, states, actions, np.array([len(actions) - 2]), np.array([5]), 40)


def test_the_self_comparison_convention_is_an_exact_rescaling_by_n(quick_data, quick_model):
    """Algorithm 1 compares x_j with itself (error 0) in every window of n steps, so its RMSE averages over n + 1
    states; leaving that zero out multiplies a window's error by exactly sqrt((n + 1) / n) (measured here on the
    model's real windows: 1.41 at n = 1, 1.05 at n = 10). The convention scales short edges down, it does not
    reorder windows of one length (README: what it does to the moving-average cost)."""
    from bench_critic.critics.algorithm1 import _masked_position_rmse
    from bench_critic.models.evaluate import regular_transitions

    ds, _, _, held_out = quick_data
    critic = ds.subset(held_out)
    tr = regular_transitions(critic.subset([int(critic.episode_ids[0])]))
    states, actions = np.vstack([tr.states, tr.next_states[-1:]]), tr.actions
    starts, n = np.array([0, 3, 17, 45, 60]), np.array([1, 2, 5, 10, 20])
    k = np.arange(n.max() + 1)
    mask = k[None] <= n[:, None]
    idx = np.where(mask, starts[:, None] + k[None], starts[:, None])
    acts = np.where(mask[:, 1:, None], actions[np.minimum(idx[:, :-1], len(actions) - 1)], 0.0)
    pred, truth = quick_model.rollout(states[starts], acts), states[idx]
    assert np.allclose(pred[:, 0, :2], truth[:, 0, :2])  # the window's first state is compared with itself
    included = _masked_position_rmse(pred, truth, mask)
    without_start = mask.copy()
    without_start[:, 0] = False
    excluded = _masked_position_rmse(pred, truth, without_start)
    assert (included > 0).all()
    np.testing.assert_allclose(excluded / included, np.sqrt((n + 1) / n), rtol=1e-6)
