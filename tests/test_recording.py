"""The Rerun recording: written from small synthetic tables, read back from the .rrd, atomic on failure."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pandas as pd
import pytest

from bench_critic.planning.problem import Workspace
from bench_critic.tracking import recording
from bench_critic.tracking.recording import RecordingError, recording_summary, replay_command, write_recording
from bench_critic.tracking.recording_layout import (
    circle_loop,
    critic_entity,
    occupied_cell_centres,
    plan_entity,
    rollout_entity,
    trail_strips,
)
from bench_critic.tracking.schemas import PATHS, PLANS

OUTCOMES = {("H-CRITIC", 3): ["success", "collision", "drop"], ("MC-DROPOUT", 5): ["missed_goal", "success", "limit"]}
N_STEPS = 12


def _problem() -> dict:
    mask = [[0, 0, 1, 0, 0], [0, 1, 1, 1, 0], [1, 1, 1, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0]]
    return {
        "goal": 0, "start": [0.0, -55.0], "goal_center": [20.0, -85.0], "goal_radius": 3.0, "success_radius": 5.0,
        "obstacles": [
            {"type": "circle", "center": [5.0, -70.0], "radius": 4.0},
            {"type": "polygon", "vertices": [[-20.0, -80.0], [-10.0, -80.0], [-10.0, -72.0], [-20.0, -72.0]]},
        ],
        "workspace": {"cell_mm": 10.0, "x0": -25.0, "y0": -100.0, "mask": mask},
    }


def _plan(variant: str, seed: int, status: str, cost: float, length: float) -> dict:
    """A plans row as the planning experiment writes it (the planner's statistics filled in)."""
    stats = {"planned_steps": N_STEPS - 1, "segments": 3, "hcritic_mean_mm": 0.1, "iterations": 100, "nodes": 50,
             "time_to_first_s": 0.5, "iteration_to_first": 10, "plan_time_s": 1.0, "nodes_per_s": 50.0,
             "model_calls": 500, "critic_calls": 400, "solutions": 2, "pruned": 1, "invalid_candidates": 3,
             "last_improvement_iteration": 40, "best_cost_trace": "[[10, 0.5, 2.0], [40, 0.8, 1.5]]"}
    return {"plan_id": f"{variant}/g0/s{seed}", "variant": variant, "goal": 0, "plan_seed": seed, "status": status,
            "cost": cost, "path_length_mm": length, **stats}


def _tables() -> tuple[pd.DataFrame, pd.DataFrame]:
    plans = PLANS.frame([_plan("H-CRITIC", 3, "solved", 1.5, 40.0), _plan("MC-DROPOUT", 5, "solved", 2.0, 45.0),
                         _plan("MC-DROPOUT", 6, "no_solution", math.nan, math.nan)])
    rows = []
    t = np.arange(N_STEPS)
    for (variant, seed), outcomes in OUTCOMES.items():
        ids = {"plan_id": f"{variant}/g0/s{seed}", "variant": variant, "goal": 0, "plan_seed": seed}
        x, y = 20.0 * t / (N_STEPS - 1), -55.0 - 30.0 * t / (N_STEPS - 1)
        critic = 0.1 + 0.01 * t
        critic[0] = math.nan  # the critic is not available at every step
        for s in t:
            rows.append({**ids, "kind": "plan", "rollout": -1, "step": int(s), "x_mm": x[s], "y_mm": y[s],
                         "critic": critic[s], "outcome": ""})
        for k, outcome in enumerate(outcomes):
            for s in t[::-1]:  # out of order on purpose: the writer sorts by step
                rows.append({**ids, "kind": "rollout", "rollout": k, "step": int(s), "x_mm": x[s] + 0.5 * k,
                             "y_mm": y[s] - 0.2 * k * s, "critic": math.nan, "outcome": outcome})
    return plans, PATHS.frame(rows)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """One recording of the synthetic run, shared by the read-back tests."""
    plans, paths = _tables()
    path = tmp_path_factory.mktemp("rec") / "recording.rrd"
    assert write_recording(path, [_problem()], plans, paths, recording_id="test-recording") == path
    return path


def test_entities_read_back(written):
    summary = recording_summary(written)
    entities = set(summary["entity_paths"])
    for name in ("workspace", "obstacles", "goal", "success", "start"):
        assert f"/world/g0/{name}" in entities
    assert "/world/g0/H-CRITIC/3/plan" in entities  # the documented layout, spelled out once
    assert "/world/g0/MC-DROPOUT/5/rollouts/2" in entities
    assert "/critic/g0/H-CRITIC/3" in entities
    for (variant, seed), outcomes in OUTCOMES.items():
        assert plan_entity(0, variant, seed) in entities
        assert critic_entity(0, variant, seed) in entities
        for k in range(len(outcomes)):
            assert rollout_entity(0, variant, seed, k) in entities
            assert f"{rollout_entity(0, variant, seed, k)}/full" in entities
    assert not any(e.startswith("/world/g0/MC-DROPOUT/6") for e in entities)  # the unsolved plan logs nothing
    assert summary["rollouts"] == sum(len(o) for o in OUTCOMES.values()) == 6
    assert summary["plans"] == 2  # solved plans only
    assert summary["blueprints"] == 1
    assert summary["entity_paths"] == sorted(summary["entity_paths"])


def test_rerun_cli_verifies(written):
    cmd = replay_command(written)
    assert cmd[-1] == str(written)
    done = subprocess.run([cmd[0], "rrd", "verify", str(written)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    plans, paths = _tables()
    target = tmp_path / "recording.rrd"
    calls = 0
    real = recording._log_rollout

    def flaky(*args, **kwargs):
        nonlocal calls
        calls += 1
        if calls == 3:
            raise RuntimeError("killed midway")
        return real(*args, **kwargs)

    monkeypatch.setattr(recording, "_log_rollout", flaky)
    with pytest.raises(RuntimeError, match="killed midway"):
        write_recording(target, [_problem()], plans, paths)
    assert calls == 3
    assert list(tmp_path.iterdir()) == []  # neither recording.rrd nor a temporary beside it


def test_failed_write_keeps_previous_recording(written, tmp_path):
    target = tmp_path / "recording.rrd"
    target.write_bytes(written.read_bytes())
    plans, paths = _tables()
    bad = paths.copy()
    bad.loc[bad.index[0], "plan_id"] = "nowhere/g0/s0"
    with pytest.raises(ValueError, match="nowhere"):
        write_recording(target, [_problem()], plans, bad)
    assert target.read_bytes() == written.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["recording.rrd"]


def test_bad_input_is_rejected_not_warned(tmp_path, monkeypatch):
    problem = _problem()
    problem["obstacles"].append({"type": "polygon", "vertices": [[0.0, 0.0, 1.0]]})
    plans, paths = _tables()
    with pytest.raises(ValueError, match="obstacle 2"):
        write_recording(tmp_path / "recording.rrd", [problem], plans, paths)
    # What only Rerun checks: without strict mode Rerun would warn, drop the entity and write the file anyway.
    monkeypatch.setattr(recording, "_LINE_RADIUS", "thick")
    with pytest.raises(ValueError):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_unreadable_file_raises_naming_it(written, tmp_path):
    truncated = tmp_path / "truncated.rrd"
    data = written.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    for bad in (truncated, tmp_path / "missing.rrd"):
        with pytest.raises(RecordingError, match=bad.name):
            recording_summary(bad)


def test_variant_names_are_escaped_consistently():
    assert plan_entity(1, "H-CRITIC", 0) == "/world/g1/H-CRITIC/0/plan"
    assert plan_entity(0, "a/b c", 2) == "/world/g0/a\\/b\\ c/2/plan"  # one part, not three
    assert critic_entity(0, "MC-DROPOUT", 4) == "/critic/g0/MC-DROPOUT/4"


def test_trail_is_thinned_but_ends_at_the_object():
    xy = np.stack([np.arange(100.0), -np.arange(100.0)], axis=1)
    strips = trail_strips(xy, max_points=10)
    assert len(strips) == len(xy)
    for t, strip in enumerate(strips):
        assert len(strip) <= 11
        assert np.array_equal(strip[0], xy[0]) and np.array_equal(strip[-1], xy[t])
    assert all(np.array_equal(s, xy[: t + 1]) for t, s in enumerate(trail_strips(xy[:10], max_points=10)))


def test_disabled_rerun_is_an_error_not_an_empty_file(tmp_path, monkeypatch):
    monkeypatch.setenv("RERUN", "off")
    plans, paths = _tables()
    with pytest.raises(RuntimeError, match="disabled"):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths)
    assert list(tmp_path.iterdir()) == []


def test_tables_are_checked_against_their_schemas(tmp_path):
    plans, paths = _tables()
    with pytest.raises(ValueError, match=r"table 'paths'.*column 'outcome' holds 'exploded'"):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths.assign(outcome="exploded"))
    with pytest.raises(ValueError, match=r"table 'plans'.*lacks column 'status'"):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans.drop(columns="status"), paths)
    assert list(tmp_path.iterdir()) == []


def test_no_solved_plan_records_the_problem_only(tmp_path):
    plans, _ = _tables()
    unsolved = plans.assign(status="no_solution")
    path = write_recording(tmp_path / "recording.rrd", [_problem()], unsolved, pd.DataFrame([]))  # no columns
    summary = recording_summary(path)
    assert summary["plans"] == summary["rollouts"] == 0
    assert "/world/g0/workspace" in summary["entity_paths"]


def test_workspace_cells_are_the_planners_own():
    problem = _problem()
    centres, cell = occupied_cell_centres(problem["workspace"])
    ws = problem["workspace"]
    planner = Workspace(ws["x0"], ws["y0"], ws["cell_mm"], np.asarray(ws["mask"], dtype=bool))
    assert cell == 10.0 and np.array_equal(centres, planner.cell_centres())
    assert centres.shape == (int(np.sum(ws["mask"])), 2) and list(centres[0]) == [0.0, -95.0]  # mask[0][2]
    loop = circle_loop([1.0, 2.0], 3.0, segments=8)
    assert len(loop) == 9 and np.array_equal(loop[0], loop[-1])
    assert np.allclose(np.hypot(loop[:, 0] - 1.0, loop[:, 1] - 2.0), 3.0)
