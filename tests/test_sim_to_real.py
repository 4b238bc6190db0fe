from __future__ import annotations

import importlib.util
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench_critic.data.episodes import COLUMNS, FAILURE_KINDS
from bench_critic.data.store import Dataset
from bench_critic.real.instrument import (
    Executions,
    at_path,
    episode_folds,
    execution_spread,
    frozen_share,
    instrument_rows,
    learnability_summary,
    load_ranges,
    matched_area,
    model_errors,
    path_length,
    read_isrr_plan,
    sample_windows,
    spread_curve,
    step_distribution,
    table_executions,
    visited_area,
    workspace_summary,
)
from bench_critic.real.unpickle import RefusedPickle

ROOT = Path(__file__).resolve().parents[1]


def dataset(lengths=(120, 150, 130), step_mm: float = 0.5, fail_last: bool = True) -> Dataset:
    """Episodes moving the object by ``u_left * step_mm`` in x per step (u_left alternating +-1 in blocks of 10),
    ``u_right * step_mm`` in y; loads 2 (left) and 4 (right) N; each episode's last step a drop if ``fail_last``."""
    frames = []
    for e, n in enumerate(lengths):
        t = np.arange(n)
        u = np.column_stack([np.where((t // 10) % 2 == 0, 1.0, -1.0), np.full(n, 0.5)])
        xy = np.vstack([[10.0 * e, 0.0], [10.0 * e, 0.0] + np.cumsum(u * step_mm, axis=0)])
        fail = ["none"] * n
        if fail_last:
            fail[-1] = "drop"
        frames.append(pd.DataFrame({
            "episode": e, "step": t, "x_mm": xy[:-1, 0], "y_mm": xy[:-1, 1], "load_left_n": 2.0, "load_right_n": 4.0,
            "u_left": u[:, 0], "u_right": u[:, 1], "next_x_mm": xy[1:, 0], "next_y_mm": xy[1:, 1],
            "next_load_left_n": 2.0, "next_load_right_n": 4.0,
            "failure": pd.Categorical(fail, categories=FAILURE_KINDS), "fail_label": 0}))
    return Dataset(pd.concat(frames, ignore_index=True)[list(COLUMNS)])


class ExactModel:
    """Knows the synthetic dynamics: x += u_left * step, y += u_right * step."""

    def __init__(self, step_mm: float = 0.5):
        self.step = step_mm

    def predict(self, states, actions):
        out = np.array(states, float)
        out[:, :2] += self.step * np.asarray(actions)
        return out

    def rollout(self, starts, actions):
        s = [np.array(starts, float)]
        for t in range(actions.shape[1]):
            s.append(self.predict(s[-1], actions[:, t]))
        return np.stack(s, axis=1)


class StillModel(ExactModel):
    def predict(self, states, actions):
        return np.array(states, float)


def test_step_distribution_reads_known_steps_at_the_stated_control_step():
    d = dataset(step_mm=0.5)
    s = step_distribution(d.table, step_s=0.4)
    step = 0.5 * np.hypot(1.0, 0.5)
    assert s["steps"] == 120 + 150 + 130 - 3  # the failing last steps are not motion
    assert s["step_mm_median"] == pytest.approx(step) and s["step_mm_max"] == pytest.approx(step)
    assert s["large_step_share"] == 0.0 and s["still_share"] == 0.0
    assert s["speed_mm_s_median"] == pytest.approx(step / 0.4)
    assert s["control_step_s"] == 0.4
    big = step_distribution(dataset(step_mm=1.0).table, step_s=0.05)
    assert big["large_step_share"] == 1.0 and big["large_step_sq_share"] == 1.0


def test_load_ranges_and_areas():
    t = dataset().table
    loads = load_ranges(t)
    assert loads["load_left_n"] == {"p1": 2.0, "p50": 2.0, "p99": 2.0}
    assert loads["load_right_n"]["p50"] == 4.0
    assert visited_area(np.array([[0.1, 0.1], [0.5, 1.9], [2.1, 0.0], [-0.1, 0.0]]), cell_mm=2.0) == 3 * 4.0
    assert visited_area(np.zeros((0, 2))) == 0.0
    w = workspace_summary(t)
    assert w["visited_area_mm2"] == visited_area(t[["x_mm", "y_mm"]].to_numpy())
    assert w["often_visited_area_mm2"] == w["cells"] * 1.0 and w["states"] == len(t)


def test_matched_area_grows_with_the_states_and_takes_whole_episodes():
    t = dataset().table
    rng = np.random.default_rng(0)
    full = matched_area(t, len(t), rng, draws=3)
    assert full["area_mm2_min"] == full["area_mm2_max"] == visited_area(t[["x_mm", "y_mm"]].to_numpy())
    part = matched_area(t, 60, rng, draws=10)
    assert part["area_mm2_max"] < full["area_mm2_mean"]
    with pytest.raises(ValueError, match="states asked"):
        matched_area(t, len(t) + 1, rng)


def test_windows_stay_inside_one_episode_and_follow_the_recording():
    d = dataset(lengths=(60, 25, 80))
    starts, actions, truth, eps = sample_windows(d, 30, 500, np.random.default_rng(1))
    assert set(np.unique(eps)) == {0, 2}  # episode 1 has 24 regular transitions: too short
    assert len(starts) == (59 - 30 + 1) + (79 - 30 + 1)  # every window that fits, once
    assert truth.shape == (len(starts), 31, 4) and actions.shape == (len(starts), 30, 2)
    np.testing.assert_allclose(np.diff(truth[..., :2], axis=1), 0.5 * actions)  # consecutive recorded steps
    np.testing.assert_allclose(truth[:, 0], starts)
    with pytest.raises(ValueError, match="no episode has 90"):
        sample_windows(d, 90, 10, np.random.default_rng(1))


def test_an_exact_model_has_no_error_and_no_change_grows_with_the_horizon():
    d = dataset()
    rng = np.random.default_rng(2)
    exact = learnability_summary([model_errors(ExactModel(), d, 100, 50, rng)], horizons=(10, 100), rng=rng)
    assert exact["one_step_position_rmse_mm"] == pytest.approx(0.0, abs=1e-12)
    assert exact["ratio_to_zero_change"] == pytest.approx(0.0, abs=1e-12)
    assert exact["zero_change_position_rmse_mm"] == pytest.approx(0.5 * np.hypot(1.0, 0.5))
    assert exact["open_loop"][100]["position_rmse_mm"] == pytest.approx(0.0, abs=1e-9)
    assert exact["open_loop"][10]["path_mm_mean"] == pytest.approx(10 * 0.5 * np.hypot(1.0, 0.5))
    z10, z100 = exact["open_loop"][10]["zero_change_rmse_mm"], exact["open_loop"][100]["zero_change_rmse_mm"]
    assert 0 < z10 < z100
    still = learnability_summary([model_errors(StillModel(), d, 100, 50, rng)], horizons=(10, 100), rng=rng)
    assert still["ratio_to_zero_change"] == pytest.approx(1.0)
    assert still["open_loop"][100]["position_rmse_mm"] == pytest.approx(still["open_loop"][100]["zero_change_rmse_mm"])
    lo, hi = still["open_loop"][100]["ci"]
    assert lo <= still["open_loop"][100]["position_rmse_mm"] <= hi
    assert len(still["curve_model_mm"]) == 101
    with pytest.raises(ValueError, match="beyond"):
        learnability_summary([model_errors(StillModel(), d, 20, 5, rng)], horizons=(40,))


def test_pooled_parts_count_every_held_out_episode_once_and_at_path_reads_distance():
    d = dataset(lengths=(110, 120, 130, 140))
    rng = np.random.default_rng(3)
    folds = episode_folds(d.episode_ids, 2, rng)
    assert sorted(np.concatenate(folds).tolist()) == [0, 1, 2, 3] and all(len(f) == 2 for f in folds)
    parts = [model_errors(StillModel(), d.subset(f), 100, 20, rng) for f in folds]
    s = learnability_summary(parts, rng=rng)
    assert s["episodes"] == 4 and s["transitions"] == 110 + 120 + 130 + 140 - 4 and s["windows"] == 40
    hit = at_path(s, 5.0)
    step = 0.5 * np.hypot(1.0, 0.5)
    assert hit["horizon"] == int(np.ceil(5.0 / step)) and hit["path_mm"] >= 5.0
    assert at_path(s, 1e6) is None
    with pytest.raises(ValueError, match="folds"):
        episode_folds([0, 1], 3, rng)


def plan(n: int = 101) -> np.ndarray:
    t = np.linspace(0, 1, n)
    return np.column_stack([50 * t, 10 * np.sin(3 * t)])


def test_offset_rollouts_spread_at_the_start_and_not_once_aligned():
    p = plan()
    offsets = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    ex = Executions("sys", "p0", "naive", p, tuple(p + o for o in offsets))
    s = execution_spread(ex)
    assert s["planned_path_mm"] == pytest.approx(path_length(p)[-1])
    assert s["rollouts"] == s["complete"] == 4 and s["frozen"] == 0
    assert s["start_spread_mm"] == pytest.approx(1.0) and s["start_offset_mm"] == pytest.approx(1.0)
    assert s["final_spread_mm"] == pytest.approx(1.0) and s["rmse_to_plan_mm"] == pytest.approx(1.0)
    assert s["final_spread_aligned_mm"] == pytest.approx(0.0, abs=1e-12)
    assert s["rmse_to_plan_aligned_mm"] == pytest.approx(0.0, abs=1e-12)
    assert s["rmse_to_plan_per_mm"] == pytest.approx(1.0 / s["planned_path_mm"])


def test_diverging_rollouts_spread_more_with_the_path_and_short_ones_are_not_complete():
    p = plan()
    t = np.linspace(0, 1, len(p))[:, None]
    rolls = [p + t * [0.0, 4.0], p - t * [0.0, 4.0], p + t * [0.0, 4.0], (p - t * [0.0, 4.0])[:40]]
    s = execution_spread(Executions("sys", "p1", "robust", p, tuple(rolls)))
    assert s["complete"] == 3 and s["start_spread_mm"] == 0.0
    centroid = 4.0 / 3  # two at +4, one at -4 at the end
    expected = np.sqrt(np.mean([(4 - centroid) ** 2, (4 - centroid) ** 2, (-4 - centroid) ** 2]))
    assert s["final_spread_aligned_mm"] == pytest.approx(expected)
    assert s["final_error_aligned_mm"] == pytest.approx(4.0)
    path, spread = spread_curve(Executions("sys", "p1", "robust", p, tuple(rolls)))
    assert len(path) == len(p) and spread[0] == 0.0
    assert np.all(np.diff(spread[:39]) > 0) and np.all(np.diff(spread[41:]) > 0)
    assert spread[-1] == pytest.approx(expected)


def test_a_frozen_rollout_is_a_lost_track_and_left_out():
    p = plan()
    frozen = np.tile(p[0], (len(p) - 2, 1))
    jitter = p.copy()
    jitter[10:15] = jitter[10]  # a short camera stall is motion still
    assert frozen_share(frozen) == 1.0 and frozen_share(jitter) == pytest.approx(5 / len(p))
    s = execution_spread(Executions("sys", "p2", "naive", p, (p, p + [0.0, 1.0], frozen)))
    assert s["frozen"] == 1 and s["rollouts"] == 2 and s["complete"] == 2
    with pytest.raises(ValueError, match="every rollout is frozen"):
        execution_spread(Executions("sys", "p3", "naive", p, (frozen,)))


def write_isrr(directory: Path, name: str, planned: np.ndarray, rollouts: list[np.ndarray]) -> Path:
    """A plan as the authors' files hold it: ``_traj.txt`` (x, y, load 1, load 2) and a protocol-2 ``_plan.pkl``."""
    directory.mkdir(parents=True, exist_ok=True)
    traj = np.column_stack([planned, np.full(len(planned), 90.0), np.full(len(planned), -100.0)])
    np.savetxt(directory / f"{name}_traj.txt", traj, delimiter=", ")
    rolls = [np.column_stack([r, np.full(len(r), 80.0), np.full(len(r), -90.0)]) for r in rollouts]
    (directory / f"{name}_plan.pkl").write_bytes(pickle.dumps(rolls, protocol=2))
    return directory / f"{name}_plan.pkl"


def test_an_isrr_plan_is_read_in_its_format(tmp_path):
    p = plan()
    pkl = write_isrr(tmp_path, "naive_goal-8.0_113.0_n1", p, [p[:-2] + 0.5, p[:50]])
    ex = read_isrr_plan(pkl, tmp_path / "naive_goal-8.0_113.0_n1_traj.txt")
    assert ex.plan == "naive_goal-8.0_113.0_n1" and ex.variant == "naive"
    np.testing.assert_allclose(ex.planned, p)
    assert [r.shape for r in ex.rollouts] == [(len(p) - 2, 2), (50, 2)]
    s = execution_spread(ex)
    assert s["complete"] == 1 and s["rmse_to_plan_aligned_mm"] < s["rmse_to_plan_mm"]


def test_an_isrr_pickle_with_code_or_the_wrong_shape_is_refused(tmp_path):
    np.savetxt(tmp_path / "t.txt", np.zeros((3, 4)), delimiter=",")

    class Evil:
        def __reduce__(self):
            return (subprocess.call, (["true"],))

    (tmp_path / "evil_plan.pkl").write_bytes(pickle.dumps([Evil()], protocol=2))
    with pytest.raises(RefusedPickle, match="subprocess"):
        read_isrr_plan(tmp_path / "evil_plan.pkl", tmp_path / "t.txt")
    (tmp_path / "flat_plan.pkl").write_bytes(pickle.dumps([np.zeros(5)], protocol=2))
    with pytest.raises(ValueError, match="rollout 0"):
        read_isrr_plan(tmp_path / "flat_plan.pkl", tmp_path / "t.txt")
    (tmp_path / "dict_plan.pkl").write_bytes(pickle.dumps({"a": 1}, protocol=2))
    with pytest.raises(ValueError, match="list of rollouts"):
        read_isrr_plan(tmp_path / "dict_plan.pkl", tmp_path / "t.txt")


def test_a_planning_runs_paths_table_gives_its_plans_and_rollouts():
    p = plan(11)
    rows = []
    for pid in ("A/g0/s0", "A/g0/s1"):
        rows += [{"plan_id": pid, "variant": "A", "kind": "plan", "rollout": -1, "step": k, "x_mm": x, "y_mm": y}
                 for k, (x, y) in enumerate(p)]
        for r in (1, 0):  # out of order on purpose
            rows += [{"plan_id": pid, "variant": "A", "kind": "rollout", "rollout": r, "step": k, "x_mm": x + r,
                      "y_mm": y} for k, (x, y) in list(enumerate(p))[::-1]]
    execs = table_executions(pd.DataFrame(rows), "ours")
    assert [e.plan for e in execs] == ["A/g0/s0", "A/g0/s1"]
    np.testing.assert_allclose(execs[0].planned, p)
    np.testing.assert_allclose(execs[0].rollouts[1], p + [1.0, 0.0])
    assert execution_spread(execs[0])["start_spread_mm"] == pytest.approx(0.5)


def _script():
    spec = importlib.util.spec_from_file_location("sim_to_real", ROOT / "scripts" / "sim_to_real.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_script_reads_the_isrr_folder_from_a_git_commit(tmp_path):
    work = tmp_path / "work"
    folder = work / "hand_control/plans/ISRR_submission"
    p = plan()
    write_isrr(folder, "naive_goal1.0_2.0_n7", p, [p[:-2], p[:-2] + 1.0])
    write_isrr(folder / "robust_goal9.0_7.0_n3_plan", "robust_goal9.0_7.0_n3", p, [p])  # a folder: skipped
    np.savetxt(folder / "robust_goal5.0_5.0_n4_plan.txt", np.zeros((2, 2)), delimiter=",")  # never rolled out
    run = lambda *a: subprocess.run(["git", "-C", str(work), *a], check=True, capture_output=True)  # noqa: E731
    run("init", "-q")
    run("add", ".")
    run("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "plans")
    commit = subprocess.run(["git", "-C", str(work), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    execs, sources, skipped = _script().isrr_executions(work / ".git", commit)
    assert [e.plan for e in execs] == ["naive_goal1.0_2.0_n7"]
    assert {s["path"].rsplit("/", 1)[1] for s in sources} == {"naive_goal1.0_2.0_n7_plan.pkl",
                                                               "naive_goal1.0_2.0_n7_traj.txt"}
    assert all(len(s["sha256"]) == 64 and s["commit"] == commit for s in sources)
    assert any("robust_goal9.0_7.0_n3_plan/" in s for s in skipped)
    assert any("robust_goal5.0_5.0_n4_plan.txt" in s for s in skipped)


def test_the_study_rebuilds_byte_identically_from_its_tables_alone(tmp_path):
    import filecmp
    import json
    import shutil
    import time

    from bench_critic.cli import main
    from bench_critic.reports.studies import wall_time

    mod = _script()
    data = {"real T42 cyl35": (dataset(step_mm=0.5), 0.4), "padded (sim, quick)": (dataset(step_mm=0.1), 0.05)}
    rng = np.random.default_rng(5)
    learn, matched, rows = {}, {}, []
    for name, (ds, step_s) in data.items():
        learn[name] = {**learnability_summary([model_errors(StillModel(), ds, 100, 30, rng)], rng=rng),
                       "protocol": f"protocol of {name}"}
        if not name.startswith("real"):
            matched[name] = {**learnability_summary([model_errors(ExactModel(0.1), ds, 100, 30, rng)], rng=rng),
                             "protocol": "fewer transitions"}
        rows += instrument_rows(name, step_s, ds, learn[name], matched.get(name))
    p = plan()
    t = np.linspace(0, 1, len(p))[:, None]
    execs = [Executions("real T42 (ISRR)", "naive_goal1.0_2.0_n7", "naive", p, (p + t, p - t, (p + 2 * t)[:60])),
             Executions("real T42 (ISRR)", "robust_goal1.0_2.0_n8", "robust", p, (p + [1.0, 0.0], p - [1.0, 0.0])),
             Executions("ours (padded, horseshoe)", "H-CRITIC/g0/s0", "H-CRITIC", p, (p, p + 0.5 * t, p - 0.5 * t))]
    check = {"files": ["hand_control/plans/results/naive.txt", "hand_control/plans/results/robust.txt"],
             "plans": 2, "agree": 1,
             "differ": [{"plan": "robust_goal1.0_2.0_n8", "ours_pct": 50.0, "theirs_pct": 60.0}]}
    sources = [{"repository": "avishais/t42_autonomous_system", "path": "hand_control/x_plan.pkl", "commit": "c" * 40,
                "sha256": "ab" * 32, "bytes": 3}]
    out, tables, rebuilt = tmp_path / "study", tmp_path / "tables", tmp_path / "rebuilt"
    readme = mod.write_study(out, "OMP_NUM_THREADS=1 python scripts/sim_to_real.py --out study", time.time() - 3,
                             data=data, keys={"real T42 cyl35": "realkey", "padded (sim, quick)": "simkey"},
                             learn=learn, learn_matched=matched, inst=pd.DataFrame(rows), execs=execs, check=check,
                             sources=sources, skipped=["hand_control/plans/ISRR_submission/other_plan/ (a folder)"],
                             horseshoe={"path": "results/horseshoe/default", "profile": "default", "commit": "d" * 40})
    written = sorted(f.name for f in out.iterdir())
    assert written == ["README.md", "authors_check.json", "curves.csv", "instrument.csv", "manifest.json",
                       "sim_to_real.png", "spread.csv", "spread_curves.csv", "step_lengths.csv", "visited_cells.csv"]
    # Only the tables and the manifest travel: the report is rebuilt from them, in a directory without either output.
    tables.mkdir()
    for f in written:
        if f not in ("README.md", "sim_to_real.png"):
            shutil.copy(out / f, tables / f)
    assert main(["report", str(tables), "--out", str(rebuilt)]) == 0
    match, mismatch, errors = filecmp.cmpfiles(out, rebuilt, written, shallow=False)
    assert match == written and not mismatch and not errors
    assert (rebuilt / "README.md").read_text() == readme
    png = (rebuilt / "sim_to_real.png").read_bytes()
    assert png.startswith(b"\x89PNG") and b"Software" not in png  # no matplotlib version in it: reproducible

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "sim_to_real" and manifest["status"] == "complete" and manifest["sources"] == sources
    assert manifest["wall_s"] >= 3
    real, sim = data["real T42 cyl35"][0].table, data["padded (sim, quick)"][0].table
    assert "`OMP_NUM_THREADS=1 python scripts/sim_to_real.py --out study`" in readme
    assert f"wall time {wall_time(manifest['wall_s'])}" in readme and manifest["git"]["commit"][:12] in readme
    assert f"| transitions | {len(real):,} | {len(sim):,} |" in readme
    assert "data keys padded (sim, quick): `simkey`" in readme and "key `realkey`" in readme
    assert "- padded (sim, quick): protocol of padded (sim, quick); data-matched: fewer transitions" in readme
    assert "our `results/horseshoe/default` study (padded hand, profile `default`, commit `dddddddddddd`)" in readme
    assert ("for 1 of 2 plans; differ: robust_goal1.0_2.0_n8 (ours 50 %, theirs 60 %)" in readme
            and "(results/naive.txt, results/robust.txt)" in readme)
    assert "`hand_control/plans/ISRR_submission/other_plan/ (a folder)`" in readme
    source = f"| avishais/t42_autonomous_system | `hand_control/x_plan.pkl` | `cccccccccccc` | 3 | `{'ab' * 32}` |"
    assert source in readme
    spread = pd.read_csv(out / "spread.csv")
    assert list(spread["group"]) == ["real T42 (ISRR) naive", "real T42 (ISRR) robust", "ours (padded, horseshoe)"]
    assert ("| planned path (mm) | " + " | ".join(f"{v:.1f} ({1})" for v in spread["planned_path_mm"])
            + f" | {spread['planned_path_mm'][:2].mean():.1f} [") in readme  # one plan per group, and both real ones
    # The open-loop curve the README reads at 4 s: 10 real steps, 80 simulated ones.
    curves = pd.read_csv(out / "curves.csv")
    at_4s = {s: curves.loc[(curves["system"] == s) & (curves["horizon"] == h), "model_mm"].item()
             for s, h in (("real T42 cyl35", 10), ("padded (sim, quick)", 80))}
    assert (f"At equal time, 4 s of open loop: real T42 cyl35 {at_4s['real T42 cyl35']:.2f} mm; padded (sim, quick) "
            f"{at_4s['padded (sim, quick)']:.2f} mm (real: 10 steps, simulated: 80 steps)") in readme
    # Derived values only: the step histogram counts every non-failing step, the cells are on the 2 mm grid.
    steps = pd.read_csv(out / "step_lengths.csv")
    assert steps.groupby("system")["steps"].sum().to_dict() == {"padded (sim, quick)": len(sim) - 3,
                                                               "real T42 cyl35": len(real) - 3}
    cells = pd.read_csv(out / "visited_cells.csv")
    assert np.allclose((cells[["x_mm", "y_mm"]] - 1) % 2, 0) and cells["states"].sum() == len(real) + len(sim)
