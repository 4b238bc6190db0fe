import filecmp
import pickle

import numpy as np
import pandas as pd
import pytest

from bench_critic.cli import main
from bench_critic.real.instrument import Executions, execution_spread
from bench_critic.real.plan_scoring import (
    OUTCOMES,
    as_plan,
    clustered_intervals,
    critic_scores,
    detectable_spearman,
    parse_name,
    plan_table,
    ranking_rows,
    read_plans,
    rmse_to_prediction,
    rollout_outcomes,
    segments,
    to_steps,
)
from bench_critic.real.t42 import ACTION_SCALE, LOAD_SCALE
from bench_critic.reports.real_plan_scoring import rebuild
from bench_critic.reports.studies import write_study_manifest


class StepsCritic:
    """Predicts 0.1 mm per step of the query (its n), whatever the state: known segment scores."""

    with_history = False
    target = "paper"

    def predict(self, queries):
        return 0.1 * np.asarray(queries)[:, 6]


class HistoryCritic:
    """Predicts the sum of the query's past u_left values: shows which actions the history holds."""

    with_history = True
    target = "paper"

    def predict(self, queries):
        return np.asarray(queries)[:, 7::2].sum(axis=1)


class StillModel:
    """Predicts no motion: each state stays where it started."""

    def rollout(self, starts, actions):
        return np.repeat(np.asarray(starts)[:, None], actions.shape[1] + 1, axis=1)


def test_to_steps_averages_four_ticks_and_scales_like_the_import():
    ticks = 10
    actions = np.array([[1.0, -1.0]] * 5 + [[-1.0, 1.0]] * 5)
    traj = np.column_stack([np.arange(ticks + 1.0), 2 * np.arange(ticks + 1.0), np.full(ticks + 1, 140.0),
                            np.full(ticks + 1, -56.0)])
    states, acts = to_steps(actions, traj)
    assert states.shape == (3, 4) and acts.shape == (2, 2)  # ceil(10 / 4) states, one action fewer
    np.testing.assert_allclose(states[:, 0], [1.5, 5.5, 8.5])  # means of ticks 0-3, 4-7, 8-9 (not the 11th row)
    np.testing.assert_allclose(states[:, 1], [3.0, 11.0, 17.0])
    np.testing.assert_allclose(states[:, 2], 140 * LOAD_SCALE)
    np.testing.assert_allclose(states[:, 3], 56 * LOAD_SCALE)  # load 2's sign flipped: positive when pulling
    np.testing.assert_allclose(acts, np.array([[1, -1], [1, -1]]) * ACTION_SCALE)  # ticks 0 and 4


def test_to_steps_refuses_a_plan_shorter_than_two_steps():
    with pytest.raises(ValueError, match="fewer than 2 control steps"):
        to_steps(np.zeros((4, 2)), np.zeros((5, 4)))


def test_segments_split_long_runs_evenly_within_the_cap():
    a, b = [0.5, -0.5], [-0.5, 0.5]
    actions = np.array([a] * 45 + [b] * 3 + [a] * 20)
    starts, steps = segments(actions, 20)
    np.testing.assert_array_equal(starts, [0, 15, 30, 45, 48])
    np.testing.assert_array_equal(steps, [15, 15, 15, 3, 20])
    starts, steps = segments(actions[:7], 3)
    np.testing.assert_array_equal(steps, [3, 2, 2])
    assert steps.sum() == 7 and starts[-1] + steps[-1] == 7
    assert segments(np.zeros((0, 2)), 5)[0].size == 0
    with pytest.raises(ValueError):
        segments(actions, 0)


def test_critic_scores_sum_mean_and_weighted_mean_of_segment_scores():
    actions = np.array([[0.5, 0.5]] * 30 + [[-0.5, 0.5]] * 6)
    states = np.zeros((37, 4))
    plan = as_plan(states, actions, 20)  # segments of 15, 15, 6 steps
    np.testing.assert_array_equal(plan.segment_durations, [15, 15, 6])
    (row,) = critic_scores(plan, {"TOY": StepsCritic()}, 40)
    assert row["segments"] == 3
    assert row["sum_mm"] == pytest.approx(3.6)
    assert row["mean_mm"] == pytest.approx(1.2)
    assert row["weighted_mm"] == pytest.approx(0.1 * (15 * 15 + 15 * 15 + 6 * 6) / 36)


def test_history_holds_the_plan_actions_before_each_segment():
    actions = np.array([[1.0, 0.0]] * 30 + [[-1.0, 0.0]] * 10)
    plan = as_plan(np.zeros((41, 4)), actions, 20)  # segments start at 0, 15, 30
    (row,) = critic_scores(plan, {"H": HistoryCritic()}, 40)
    # history sums of u_left: nothing before step 0, 15 steps of +1 before 15, 30 before 30 (zero-padded)
    assert row["sum_mm"] == pytest.approx(0 + 15 + 30)


def test_parse_name_reads_variant_and_goal():
    variant, goal = parse_name("robust_goal1.69000005722_80.0_n40140")
    assert variant == "robust"
    np.testing.assert_allclose(goal, [1.69000005722, 80.0])
    np.testing.assert_allclose(parse_name("naive_goal-25.0_65.0_n64873")[1], [-25.0, 65.0])
    with pytest.raises(ValueError, match="not an ISRR plan name"):
        parse_name("something_else")


def _executions(planned, rollouts):
    return Executions("real", "p", "naive", np.asarray(planned, float), tuple(np.asarray(r, float) for r in rollouts))


def test_rollout_outcomes_reach_completion_and_frozen_rollouts():
    planned = np.column_stack([np.arange(41.0), np.zeros(41)])  # 40 mm along x, goal at its end
    goal = np.array([40.0, 0.0])
    complete = planned[:40] + [1.0, 1.0]  # N - 1 rows, as the authors' files hold: ends 1.4 mm from the goal
    short = planned[:20] + [0.0, 2.0]  # failed early, far from the goal
    frozen = np.zeros((40, 2))  # a lost camera track
    ex = _executions(planned, [complete, short, frozen])
    out = rollout_outcomes(ex, goal)
    assert len(out) == 2  # the frozen one is left out
    assert out["complete"].tolist() == [True, False]
    assert out["reached"].tolist() == [True, False]
    np.testing.assert_allclose(out["rmse_authors_mm"], [0.0, 0.0])  # start-aligned: the offsets vanish
    assert out["rmse_authors_mm"].mean() == pytest.approx(execution_spread(ex)["rmse_to_plan_aligned_mm"])
    assert len(rollout_outcomes(ex, goal, max_frozen_share=1.1)) == 3  # counted as the authors did


def test_rollout_rmse_matches_execution_spread_on_a_bent_rollout():
    planned = np.column_stack([np.arange(21.0), np.zeros(21)])
    bent = np.column_stack([np.arange(20.0), 0.1 * np.arange(20.0) ** 1.5]) + [3.0, -2.0]
    ex = _executions(planned, [bent, bent[:12] * 1.1])
    out = rollout_outcomes(ex, np.array([20.0, 0.0]))
    assert out["rmse_authors_mm"].mean() == pytest.approx(execution_spread(ex)["rmse_to_plan_aligned_mm"])


def test_rmse_to_prediction_block_averages_the_rollout():
    rollout = np.column_stack([np.arange(12.0), np.zeros(12)]) + [5.0, 5.0]
    predicted = np.array([[1.5, 0.0], [5.5, 0.0], [9.5, 0.0]])  # the 4-tick means, shifted start
    np.testing.assert_allclose(rmse_to_prediction(predicted, (rollout,)), [0.0], atol=1e-12)
    assert rmse_to_prediction(predicted + [0.0, 1.0], (rollout,))[0] == pytest.approx(0.0)  # aligned starts
    bent = predicted + [[0.0, 0.0], [0.0, 1.0], [0.0, 1.0]]
    assert rmse_to_prediction(bent, (rollout,))[0] == pytest.approx(np.sqrt(2 / 3))


def _write_plan(folder, name, ticks, rollouts):
    actions = np.array([[1.0, -1.0]] * (ticks // 2) + [[1.0, 1.0]] * (ticks - ticks // 2))
    traj = np.column_stack([np.linspace(0, 10, ticks + 1), np.linspace(60, 70, ticks + 1),
                            np.full(ticks + 1, 100.0), np.full(ticks + 1, -50.0)])
    np.savetxt(folder / f"{name}_plan.txt", actions, delimiter=", ")
    np.savetxt(folder / f"{name}_traj.txt", traj, delimiter=", ")
    with open(folder / f"{name}_plan.pkl", "wb") as fh:
        pickle.dump([np.column_stack([traj[:n, :2] + 0.5, traj[:n, 2:]]) for n in rollouts], fh, protocol=2)


@pytest.fixture
def isrr_folder(tmp_path):
    _write_plan(tmp_path, "naive_goal10.0_70.0_n1", 40, [39, 39, 20])
    _write_plan(tmp_path, "robust_goal10.0_70.0_n2", 80, [79, 30, 30])
    _write_plan(tmp_path, "naive_goal-5.0_65.0_n3", 60, [59, 59, 59])
    np.savetxt(tmp_path / "naive_goal22.0_118.0_n4_plan.txt", np.array([[1.0, 1.0]]), delimiter=", ")
    (tmp_path / "robust_goal90.0_72.0_n5_plan").mkdir()
    return tmp_path


def test_read_plans_reads_the_isrr_folder_and_says_what_it_skipped(isrr_folder):
    plans, skipped = read_plans(isrr_folder)
    assert [p.name for p in plans] == ["naive_goal-5.0_65.0_n3", "naive_goal10.0_70.0_n1", "robust_goal10.0_70.0_n2"]
    assert [len(p.executions.rollouts) for p in plans] == [3, 3, 3]
    assert plans[1].tick_actions.shape == (40, 2) and plans[1].tick_traj.shape == (41, 4)
    assert any("n4_plan.txt" in s and "not rolled out" in s for s in skipped)
    assert any("n5_plan/" in s for s in skipped)


def test_plan_table_rows_outcomes_and_scores(isrr_folder):
    plans, _ = read_plans(isrr_folder)
    table, rollouts = plan_table(plans, StillModel(), {"TOY": StepsCritic()}, 40, 5)
    assert len(table) == 3 and len(rollouts) == 9
    t = table.set_index("plan")
    assert t.loc["naive_goal10.0_70.0_n1", "planned_steps"] == 9  # ceil(40 / 4) - 1
    assert t.loc["naive_goal10.0_70.0_n1", "complete"] == 2
    assert t.loc["robust_goal10.0_70.0_n2", "failure_rate"] == pytest.approx(2 / 3)
    assert t.loc["naive_goal10.0_70.0_n1", "reached"] == 3  # every rollout ends within 10 mm of (10, 70)
    assert t.loc["naive_goal-5.0_65.0_n3", "miss_rate"] == 1.0
    assert t.loc["naive_goal10.0_70.0_n1", "TOY:sum_mm"] == pytest.approx(0.9)  # 9 steps x 0.1
    assert np.all(t["rmse_ours_mm"] > 0)  # a model that predicts no motion misses a moving rollout


def _synthetic_plans(n=12, seed=0):
    rng = np.random.default_rng(seed)
    score = rng.permutation(n).astype(float)
    reached = (score < n / 2).astype(int) * 10  # low scores reach, high scores miss: a perfect ranking
    return pd.DataFrame({"plan": [f"p{i}" for i in range(n)], "goal": [f"g{i // 2}" for i in range(n)],
                         "path_length_mm": -score, "planned_steps": np.arange(n) + 10, "TOY:sum_mm": score,
                         "TOY:mean_mm": score, "TOY:weighted_mm": score, "rollouts": 10, "reached": reached,
                         "complete": 10 - reached, "rmse_authors_mm": 2 * score + 1,
                         "rmse_ours_mm": -score, "miss_rate": 1 - reached / 10, "failure_rate": reached / 10})


def _rollouts(plans):
    rows = []
    for r in plans.to_dict("records"):
        for k in range(r["rollouts"]):
            rows.append({"plan": r["plan"], "rollout": k, "reached": k < r["reached"], "complete": k < r["complete"],
                         "rmse_authors_mm": r["rmse_authors_mm"], "rmse_ours_mm": r["rmse_ours_mm"]})
    return pd.DataFrame(rows)


def test_ranking_rows_get_known_answers():
    plans = _synthetic_plans()
    out = ranking_rows(plans, _rollouts(plans), ["TOY"], resamples=50, seed=1)
    get = lambda score, outcome, stat: out[(out["score"] == score) & (out["outcome"] == outcome)  # noqa: E731
                                           & (out["statistic"] == stat)].iloc[0]
    assert get("TOY:mean_mm", "rmse_authors_mm", "spearman")["estimate"] == pytest.approx(1.0)
    assert get("TOY:mean_mm", "rmse_ours_mm", "spearman")["estimate"] == pytest.approx(-1.0)
    assert get("TOY:mean_mm", "miss_rate", "auc")["estimate"] == pytest.approx(1.0)
    assert get("TOY:mean_mm", "miss_rate", "spearman")["estimate"] > 0.8  # ties in the rate, same sign
    assert get("path length (mm)", "miss_rate", "auc")["estimate"] == pytest.approx(0.0)  # the reverse order
    # here the low-score plans fail every rollout: a score that ranks failures in reverse
    assert get("TOY:mean_mm", "failure_rate", "auc")["estimate"] == pytest.approx(0.0)
    row = get("TOY:sum_mm", "rmse_authors_mm", "spearman")
    assert row["low"] <= row["estimate"] <= row["high"] and row["plans"] == 12


def test_ranking_rows_are_near_zero_for_an_unrelated_score():
    rng = np.random.default_rng(3)
    plans = _synthetic_plans(n=200)
    noise = rng.normal(size=200)
    for column in ("TOY:sum_mm", "TOY:mean_mm", "TOY:weighted_mm"):
        plans[column] = noise
    out = ranking_rows(plans, _rollouts(plans), ["TOY"], resamples=50, seed=1)
    r = out[(out["score"] == "TOY:mean_mm") & (out["outcome"] == "rmse_authors_mm")].iloc[0]
    assert abs(r["estimate"]) < 0.2 and r["low"] < 0 < r["high"]


def test_clustered_intervals_resample_goals():
    plans = _synthetic_plans()
    c = clustered_intervals(plans, "TOY:mean_mm", "rmse_authors_mm", resamples=100)
    assert c["clusters"] == 6 and c["spearman"] == pytest.approx(1.0)
    assert c["spearman_low"] == pytest.approx(1.0)  # every resample keeps the perfect order
    m = clustered_intervals(plans, "TOY:mean_mm", "miss_rate", resamples=100)
    assert m["auc"] == pytest.approx(1.0) and np.isfinite(m["auc_low"])


def test_detectable_spearman_shrinks_with_more_plans():
    d22 = detectable_spearman(22)
    assert 0.40 < d22["critical_abs_rho"] < 0.45  # the textbook two-sided 5 % value for n = 22 is about 0.43
    assert 0.5 < d22["rho_at_power"] < 0.65
    assert detectable_spearman(100)["rho_at_power"] < d22["rho_at_power"]


def _study(folder):
    """A study directory as scripts/real_plan_scoring.py writes it, from 12 synthetic plans scored by one critic."""
    plans = _synthetic_plans().assign(variant=["naive", "robust"] * 6, frozen=[1] + [0] * 11)
    plans["path_length_mm"] = 40 + plans["TOY:sum_mm"]
    plans["rmse_ours_mm"] = 20 - plans["TOY:sum_mm"]
    ranking = ranking_rows(plans, _rollouts(plans), ["TOY"], resamples=50, seed=1)
    clustered = pd.DataFrame([{"score": c, "outcome": o, **clustered_intervals(plans, c, o, resamples=50, seed=1)}
                              for c in ("TOY:mean_mm", "planned_steps", "path_length_mm") for o in OUTCOMES])
    for name, df in (("scores", plans), ("ranking", ranking), ("clustered", clustered)):
        (folder / f"{name}.csv").write_text(df.to_csv(index=False, float_format="%.6g"))
    source = {"repository": "owner/repo", "path": "plans/p0_plan.pkl", "commit": "a" * 40, "bytes": 12345,
              "sha256": "b" * 64}
    setup = {"recorded_episodes": 3, "recorded_steps": 1234, "model_episodes": 1, "model_transitions": 400,
             "critic_episodes": 2, "critic_transitions": 800, "critic_samples": 200, "n_range": [1, 5],
             "n_history": 8}
    write_study_manifest(folder, "real_plan_scoring", "python scripts/real_plan_scoring.py --out x", [source],
                         scenario="scenarios/toy.yaml", profile="quick", recorded="toy-rec", cache_dir="/nowhere",
                         samples=None, resamples=50, seed=1, critics=["TOY"], setup=setup,
                         keys={"data": "d" * 16, "model": "m" * 16}, skipped=["q_plan.txt (no _plan.pkl)"],
                         cross_check={"plans": 12, "same": 11, "differ": ["p3 (ours 10 / 0 %, theirs (20, 0))"]},
                         power=detectable_spearman(len(plans)))
    return plans


def test_report_rebuilds_the_study_byte_identically_from_its_tables(tmp_path):
    study = tmp_path / "study"
    study.mkdir()
    _study(study)
    text = rebuild(study)
    assert (study / "README.md").read_text() == text
    out = tmp_path / "rebuilt"
    assert main(["report", str(study), "--out", str(out)]) == 0
    names = ["README.md", "clustered.csv", "manifest.json", "ranking.csv", "scores.csv"]
    assert sorted(p.name for p in out.iterdir()) == names
    for name in names:
        assert filecmp.cmp(study / name, out / name, shallow=False), name
    # the values come from the tables and the manifest
    assert "| TOY:mean_mm | 12 | +1.00 [+1.00, +1.00] | -1.00 [-1.00, -1.00] |" in text  # the perfect ranking
    assert "Plans: 12 (6 naive, 6 robust) towards 6 goals; 120 kept rollouts (1 frozen ones left out)" in text
    assert "Skipped: q_plan.txt (no _plan.pkl)." in text
    assert "for 11 of 12 plans; differ: p3 (ours 10 / 0 %, theirs (20, 0))." in text
    assert "(3 episodes, 1,234 steps at 2.5 Hz)" in text
    assert "critics on Algorithm 1's 200 samples (n in [1, 5], n_h = 8)" in text and "0.25 samples per" in text
    assert "Planned steps 10-21, paths 40-51 mm" in text
    assert "Resampling whole goals instead of plans (6 goals;" in text
    assert "| planned_steps | " in text and "| TOY:sum_mm \\| steps | 12 |" in text
    d = detectable_spearman(12)
    assert f"With 12 independent plans a Spearman needs |rho| >= {d['critical_abs_rho']:.2f}" in text
    assert "## What 12 plans can and cannot decide" in text
    assert f"| owner/repo | `plans/p0_plan.pkl` | `{'a' * 12}` | 12,345 | `{'b' * 64}` |" in text
    assert "`/nowhere/recorded/toy-rec` (data key `dddddddddddddddd`" in text
    assert "python scripts/real_plan_scoring.py --out x" in text
