"""The recording of execution with feedback and of the particle planner: each replan's plan appears at the step it
was made, and a particle plan's living particles at each of its segment ends."""

from __future__ import annotations

import numpy as np
import pytest
from test_recording import _chunks, _problem, _tables

from bench_critic.tracking.recording import TIMELINE, recording_summary, write_recording
from bench_critic.tracking.recording_feedback import particles_entity, replan_entity
from bench_critic.tracking.schemas import PARTICLES, REPLAN_PATHS, REPLANS

PLAN = {"plan_id": "H-CRITIC/g0/s3", "variant": "H-CRITIC", "goal": 0, "plan_seed": 3}
REPLAN_AT = {1: 4, 2: 8}  # replan -> the steps rollout 0 had executed when it was made


def _replans():
    rows, paths = [], []
    for j, step in REPLAN_AT.items():
        rows.append({**PLAN, "rollout": 0, "replan": j, "step": step, "start_x_mm": 1.0, "start_y_mm": -60.0,
                     "start_load_left_n": 1.0, "start_load_right_n": 1.0, "status": "solved", "planned_steps": 5,
                     "executed_steps": 4, "plan_time_s": 0.1, "iterations": 10, "cost": 1.0, "path_length_mm": 5.0})
        paths += [{**PLAN, "rollout": 0, "replan": j, "step": t, "x_mm": 1.0 + t + j, "y_mm": -60.0 - t}
                  for t in range(6)]
    return REPLANS.frame(rows), REPLAN_PATHS.frame(paths)


def _particles():
    rows = []
    for segment, step in enumerate((0, 5, 11)):
        for i in range(6):
            alive = not (segment == 2 and i >= 4)  # two of six dead at the end
            rows.append({**PLAN, "segment": segment, "step": step, "particle": i, "alive": alive,
                         "x_mm": float(i + segment) if alive else np.nan, "y_mm": -60.0 if alive else np.nan})
    return PARTICLES.frame(rows)


def test_replans_appear_at_their_steps_and_particles_at_their_segment_ends(tmp_path):
    plans, paths = _tables()
    replans, replan_paths = _replans()
    path = write_recording(tmp_path / "r.rrd", [_problem()], plans, paths, replans=replans, replan_paths=replan_paths,
                           particles=_particles())
    entities = set(recording_summary(path)["entity_paths"])
    assert {replan_entity(0, "H-CRITIC", 3, 0), particles_entity(0, "H-CRITIC", 3)} <= entities
    [strips] = [c for c in _chunks(path, "LineStrips2D:strips", static=False)
                if c.entity_path == replan_entity(0, "H-CRITIC", 3, 0)]
    batch = strips.to_record_batch()
    assert batch.column(TIMELINE).to_pylist() == [4, 8]
    got = batch.column("LineStrips2D:strips").to_pylist()
    for (j, _), row in zip(REPLAN_AT.items(), got, strict=True):
        np.testing.assert_allclose(np.array(row[0]), [[1.0 + t + j, -60.0 - t] for t in range(6)], atol=1e-4)
    [points] = [c for c in _chunks(path, "Points2D:positions", static=False)
                if c.entity_path == particles_entity(0, "H-CRITIC", 3)]
    batch = points.to_record_batch()
    assert batch.column(TIMELINE).to_pylist() == [0, 5, 11]
    assert [len(row) for row in batch.column("Points2D:positions").to_pylist()] == [6, 6, 4]  # the dead not drawn


def test_feedback_tables_of_unknown_plans_or_replans_are_refused(tmp_path):
    plans, paths = _tables()
    replans, replan_paths = _replans()
    with pytest.raises(ValueError, match="particles refer to plans"):
        write_recording(tmp_path / "r.rrd", [_problem()], plans, paths, particles=_particles().assign(plan_id="x"))
    with pytest.raises(ValueError, match="which the replans table lacks"):
        write_recording(tmp_path / "r.rrd", [_problem()], plans, paths, replans=replans.iloc[:1],
                        replan_paths=replan_paths)
    with pytest.raises(ValueError, match="unknown tables"):
        write_recording(tmp_path / "r.rrd", [_problem()], plans, paths, particle=_particles())
    assert list(tmp_path.iterdir()) == []
