"""The instrument measurements: smoothness, workspace extent and connectivity, learnability."""

import numpy as np
import pandas as pd
import pytest

from bench_critic.evaluation.instrument import instrument_lines, learnability, smoothness, workspace_extent


def _table(steps_x: np.ndarray, failures=None, y0: float = -90.0) -> pd.DataFrame:
    """Transitions along x with the given step lengths (mm), one episode."""
    x = np.concatenate([[0.0], np.cumsum(steps_x)])
    n = len(steps_x)
    return pd.DataFrame({"episode": 0, "step": np.arange(n), "x_mm": x[:-1], "y_mm": y0, "next_x_mm": x[1:],
                         "next_y_mm": y0, "failure": failures if failures is not None else ["none"] * n})


def test_smoothness_counts_large_steps_and_the_squared_motion_they_carry():
    steps = np.full(1000, 0.1)
    steps[10] = 2.0
    s = smoothness(_table(steps))
    assert s["steps"] == 1000
    assert s["large_step_share"] == pytest.approx(1 / 1000)
    assert s["large_step_sq_share"] == pytest.approx(4.0 / (999 * 0.01 + 4.0))
    assert s["step_mm_max"] == pytest.approx(2.0) and s["step_mm_median"] == pytest.approx(0.1)


def test_a_failing_transition_is_not_motion():
    steps = np.full(100, 0.1)
    steps[-1] = 30.0  # the fall of a drop
    s = smoothness(_table(steps, failures=["none"] * 99 + ["drop"]))
    assert s["steps"] == 99 and s["large_step_share"] == 0.0 and s["step_mm_max"] == pytest.approx(0.1)


def test_workspace_extent_sees_width_height_and_a_gap():
    rng = np.random.default_rng(0)
    blob = rng.uniform([-10, -100], [10, -80], size=(20_000, 2))
    one = pd.DataFrame({"x_mm": blob[:, 0], "y_mm": blob[:, 1]})
    w = workspace_extent(one, cell_mm=1.0, min_visits=5)
    assert w["width_mm"] == pytest.approx(19.6, abs=0.3) and w["height_mm"] == pytest.approx(19.6, abs=0.3)
    assert w["components"] == 1 and w["largest_component_share"] == 1.0
    two = pd.DataFrame({"x_mm": np.r_[blob[:, 0], blob[:, 0] + 40], "y_mm": np.r_[blob[:, 1], blob[:, 1]]})
    w2 = workspace_extent(two, cell_mm=1.0, min_visits=5)
    assert w2["components"] == 2 and w2["largest_component_share"] == pytest.approx(0.5, abs=0.02)


def test_learnability_of_the_quick_model_on_held_out_episodes(quick_data, quick_model):
    ds, _, _, held_out = quick_data
    lr = learnability(quick_model, ds.subset(held_out), seed=0, windows=100)
    assert lr["one_step_position_rmse_mm"] < 0.6 * lr["zero_change_position_rmse_mm"]
    assert lr["ratio_to_zero_change"] == pytest.approx(lr["one_step_position_rmse_mm"]
                                                       / lr["zero_change_position_rmse_mm"])
    assert lr["open_loop_position_rmse_mm"] > lr["one_step_position_rmse_mm"]  # errors accumulate
    again = learnability(quick_model, ds.subset(held_out), seed=0, windows=100)
    assert again == lr  # seeded windows


def test_the_report_rows_name_each_goal(quick_data, quick_model):
    ds, _, _, held_out = quick_data
    m = {"hand": {"model": "padded", "version": 2}, "smoothness": smoothness(ds.table),
         "workspace": workspace_extent(ds.table), "learnability": learnability(quick_model, ds.subset(held_out), 0)}
    text = "\n".join(instrument_lines(m))
    for goal in ("<= 0.1 %", ">= 55 x 40", "<= 0.5", "connected"):
        assert goal in text


def test_random_episodes_end_in_drops_overloads_and_limits(quick_data):
    """Still a real hand: random actions end episodes in every kind of failure, none dominating."""
    ds = quick_data[0]
    ends = ds.table.groupby("episode")["failure"].last().astype(str).value_counts()
    for kind in ("drop", "overload", "limit"):
        assert ends.get(kind, 0) >= 5, ends.to_dict()
    assert ends.max() < 0.7 * ends.sum()
