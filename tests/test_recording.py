"""The Rerun recording: written from small synthetic tables, read back from the .rrd, atomic on failure."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

from bench_critic.planning.problem import Workspace
from bench_critic.tracking import recording
from bench_critic.tracking.recording import (
    COMMIT_LIMIT_BYTES,
    TIMELINE,
    RecordingError,
    blueprint_views,
    outcome_color,
    recording_summary,
    replay_command,
    write_recording,
)
from bench_critic.tracking.recording_blueprint import HAND_LOOK_MM, hand_offset
from bench_critic.tracking.recording_layout import (
    STEP_MAX_POINTS,
    STRIP_MAX_POINTS,
    circle_loop,
    ends_entity,
    finger_capsules,
    hand_entity,
    lines_entity,
    occupied_cell_centres,
    plan_entity,
    plan_root,
    rollout_entity,
    series_root,
    thinned,
    tree_entity,
    workspace_mask,
)
from bench_critic.tracking.schemas import HAND_POSES, PATHS, PLANS, TREE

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


def _plan(variant: str, seed: int, status: str, cost: float, length: float, n_steps: int = N_STEPS) -> dict:
    """A plans row as the planning experiment writes it (the planner's statistics filled in)."""
    stats = {"planned_steps": n_steps - 1, "segments": 3, "hcritic_mean_mm": 0.1, "iterations": 100, "nodes": 50,
             "time_to_first_s": 0.5, "iteration_to_first": 10, "plan_time_s": 1.0, "nodes_per_s": 50.0,
             "model_calls": 500, "critic_calls": 400, "solutions": 2, "pruned": 1, "invalid_candidates": 3,
             "last_improvement_iteration": 40, "best_cost_trace": "[[10, 0.5, 2.0], [40, 0.8, 1.5]]"}
    return {"plan_id": f"{variant}/g0/s{seed}", "variant": variant, "goal": 0, "plan_seed": seed, "status": status,
            "cost": cost, "path_length_mm": length, **stats}


def _rollout_xy(k: int, t: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    return 20.0 * t / (n_steps - 1) + 0.5 * k, -55.0 - 30.0 * t / (n_steps - 1) - 0.2 * k * t


def _tables(n_steps: int = N_STEPS, outcomes: dict | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Plans and paths of a small run: the plans in ``outcomes`` (default :data:`OUTCOMES`) solved, with ``n_steps``
    planned and rolled-out steps (rollout ``k`` of a plan ends ``k`` steps early), and one unsolved plan."""
    outcomes = OUTCOMES if outcomes is None else outcomes
    plans = PLANS.frame([*(_plan(v, s, "solved", 1.5, 40.0, n_steps) for v, s in outcomes),
                         _plan("MC-DROPOUT", 6, "no_solution", math.nan, math.nan, n_steps)])
    rows = []
    t = np.arange(n_steps)
    for (variant, seed), plan_outcomes in outcomes.items():
        ids = {"plan_id": f"{variant}/g0/s{seed}", "variant": variant, "goal": 0, "plan_seed": seed}
        x, y = _rollout_xy(0, t, n_steps)
        critic = 0.1 + 0.01 * t
        critic[0] = math.nan  # the critic is not available at every step
        for s in t:
            rows.append({**ids, "kind": "plan", "rollout": -1, "step": int(s), "x_mm": x[s], "y_mm": y[s],
                         "critic": critic[s], "outcome": ""})
        for k, outcome in enumerate(plan_outcomes):
            x, y = _rollout_xy(k, t, n_steps)
            for s in t[: n_steps - k][::-1]:  # out of order on purpose: the writer sorts by step
                rows.append({**ids, "kind": "rollout", "rollout": k, "step": int(s), "x_mm": x[s], "y_mm": y[s],
                             "critic": math.nan, "outcome": outcome})
    return plans, PATHS.frame(rows)


def _chunks(path, component: str, static: bool, store=None) -> list:
    """The chunks of the recording (or of ``store``) holding ``component``, only that column kept."""
    reader = RrdReader(path)
    return list(reader.stream(store=store).filter(is_static=static, components=component))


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
    # the documented layout, spelled out once: variant, plan seed and rollout in the path
    assert "/world/g0/H-CRITIC/seed3/plan" in entities
    assert "/world/g0/MC-DROPOUT/seed5/rollout2" in entities
    assert "/world/g0/MC-DROPOUT/seed5/ends" in entities
    assert "/errors/g0/H-CRITIC/seed3/predicted" in entities
    for variant, seed in OUTCOMES:
        assert plan_entity(0, variant, seed) in entities
        # without hand poses or trees each variant's lowest solved seed is the plan with detail: its series
        assert f"{series_root('errors', 0, variant, seed)}/predicted" in entities
        assert f"{series_root('planner', 0, variant, seed)}" in entities  # its best-cost trace
        assert ends_entity(0, variant, seed) in entities and lines_entity(0, variant, seed) in entities
        assert all(rollout_entity(0, variant, seed, k) in entities for k in range(len(OUTCOMES[variant, seed])))
    assert not any(e.startswith("/world/g0/MC-DROPOUT/seed6") for e in entities)  # the unsolved plan logs nothing
    assert not any("trail" in e for e in entities)
    assert summary["rollouts"] == sum(len(o) for o in OUTCOMES.values()) == 6
    assert summary["plans"] == 2  # solved plans only
    # N_STEPS <= STEP_MAX_POINTS: every step logged; rollout k of a plan ends k steps early
    assert summary["step_points"] == 2 * N_STEPS + 2 * (3 * N_STEPS - 3)
    assert summary["ends"] == 6  # one marker per rollout, at its last step
    assert summary["hands"] == 0  # without hand poses no hand is drawn
    assert summary["blueprints"] == 1
    assert summary["entity_paths"] == sorted(summary["entity_paths"])


def test_each_rollout_is_its_own_entity_in_its_outcome_colour(written):
    """A rollout's points are its positions at its own steps, in its outcome's colour; its line is labelled with its
    outcome (the plan's ``lines``); the plan's end markers sit at each rollout's last step and say how it ended."""
    outcomes = OUTCOMES[("MC-DROPOUT", 5)]
    temporal = {c.entity_path: c for c in _chunks(written, "Points2D:positions", static=False)}
    colors = {c.entity_path: c for c in _chunks(written, "Points2D:colors", static=False)}
    for k, outcome in enumerate(outcomes):
        entity = rollout_entity(0, "MC-DROPOUT", 5, k)
        batch = temporal[entity].to_record_batch()
        steps = batch.column(TIMELINE).to_pylist()
        assert steps == list(range(N_STEPS - k))
        expected = np.stack(_rollout_xy(k, np.arange(N_STEPS - k), N_STEPS), axis=1)
        got = np.array([row[0] for row in batch.column("Points2D:positions").to_pylist()])
        assert np.allclose(got, expected, atol=1e-4)
        o = outcome_color(outcome)
        rgba = (o[0] << 24) | (o[1] << 16) | (o[2] << 8) | 255
        assert all(row == [rgba] for row in colors[entity].to_record_batch().column("Points2D:colors").to_pylist())
    lines = lines_entity(0, "MC-DROPOUT", 5)
    [labels] = [c for c in _chunks(written, "LineStrips2D:labels", static=True) if c.entity_path == lines]
    assert labels.to_record_batch().column("LineStrips2D:labels").to_pylist() == [
        [f"MC-DROPOUT/g0/s5 rollout {k}: {o}" for k, o in enumerate(outcomes)]]
    [strips] = [c for c in _chunks(written, "LineStrips2D:strips", static=True) if c.entity_path == lines]
    assert [len(line) for line in strips.to_record_batch().column("LineStrips2D:strips").to_pylist()[0]] == [
        N_STEPS - k for k in range(len(outcomes))]
    ends = temporal[ends_entity(0, "MC-DROPOUT", 5)].to_record_batch()
    assert ends.column(TIMELINE).to_pylist() == [N_STEPS - 3, N_STEPS - 2, N_STEPS - 1]  # rollout 2 ends first
    [labels] = [c for c in _chunks(written, "Points2D:labels", static=False)
                if c.entity_path == ends_entity(0, "MC-DROPOUT", 5)]
    assert labels.to_record_batch().column("Points2D:labels").to_pylist() == [
        [f"rollout {k}: {outcomes[k]}"] for k in (2, 1, 0)]


def _ranges_by_view(path) -> dict[str, tuple[str, list]]:
    """Each view of the file's blueprint: its class and its visible time ranges as
    ``[(timeline, (start kind, value), (end kind, value))]``."""
    blueprint = RrdReader(path).blueprints()
    assert len(blueprint) == 1
    classes, ranges = {}, {}
    for chunk in _chunks(path, "ViewBlueprint:class_identifier", static=False, store=blueprint[0]):
        classes[chunk.entity_path] = chunk.to_record_batch().column("ViewBlueprint:class_identifier")[0][0].as_py()

    def boundary(union) -> tuple[str, int | None]:
        code = union.type_codes[0].as_py()
        child = list(union.type.type_codes).index(code)
        return union.type.field(child).name, union.field(child)[union.offsets[0].as_py()].as_py()

    for chunk in _chunks(path, "VisibleTimeRanges:ranges", static=False, store=blueprint[0]):
        items = chunk.to_record_batch().column("VisibleTimeRanges:ranges")[0].values
        ranges[chunk.entity_path.removesuffix("/VisibleTimeRanges")] = [
            (items.field("timeline")[i].as_py(), boundary(items.field("range").field("start")[i : i + 1]),
             boundary(items.field("range").field("end")[i : i + 1])) for i in range(len(items))]
    return {view: (cls, ranges.get(view, [])) for view, cls in classes.items()}


def _views(path) -> dict[str, dict]:
    return {v["entity"]: v for v in blueprint_views(path)}


def test_blueprint_has_a_panel_per_variant_the_hand_and_the_series(written):
    views = list(_views(written).values())
    spatial = [v for v in views if v["class"] == "2D"]
    assert sorted(v["name"] for v in spatial) == ["H-CRITIC", "MC-DROPOUT"]  # one panel per variant
    for v in spatial:  # each shows the problem and its own variant's plans only
        assert v["origin"] == "/world"
        assert f"/world/g0/{v['name']}/**" in v["contents"]
        assert all(f"/world/g0/{part}" in v["contents"] for part in ("workspace", "obstacles", "goal", "start"))
        assert not any(other in q for q in v["contents"] for other in ("H-CRITIC", "MC-DROPOUT")
                       if other != v["name"])
    [hand] = [v for v in views if v["class"] == "3D"]
    assert hand["origin"] == "/hand/g0"
    series = {v["name"]: v for v in views if v["class"] == "TimeSeries"}
    assert {v["origin"] for v in series.values()} == {"/loads/g0", "/actions/g0", "/errors", "/planner"}
    # without hand poses or trees the plans with detail are each variant's lowest solved seed
    [errors] = [v for v in series.values() if v["origin"] == "/errors"]
    assert sorted(errors["contents"]) == ["/errors/g0/H-CRITIC/seed3/**", "/errors/g0/MC-DROPOUT/seed5/**"]
    assert sum(v["class"] == "TextDocument" for v in views) == 2  # the legend, beside the panels and the planner
    # legends off in a goal's series (they covered half of each plot); above the falling best costs in the planner's
    for v in series.values():
        assert v["legend"] == ({"visible": None, "corner": 2} if v["origin"] == "/planner"  # Corner2D.RightTop
                               else {"visible": False, "corner": None}), v["name"]
    # the side panels: the blueprint open (it lists what is hidden), the selection and the time panel collapsed
    store = RrdReader(written).blueprints()[0]
    states = {c.entity_path: c.to_record_batch().column(f"{kind}:state")[0].as_py()
              for kind in ("PanelBlueprint", "TimePanelBlueprint")
              for c in _chunks(written, f"{kind}:state", static=False, store=store)}
    assert states == {"/blueprint_panel": [3], "/selection_panel": [2], "/time_panel": [2]}  # expanded, collapsed


def test_blueprint_shows_the_step_timeline_up_to_the_cursor_in_2d_views(written):
    views = _ranges_by_view(written)
    assert sorted({cls for cls, _ in views.values()}) == ["2D", "3D", "TextDocument", "TimeSeries"]
    for cls, ranges in views.values():
        if cls == "2D":  # from the start of the timeline (infinite) to the cursor itself
            assert ranges == [(TIMELINE, ("Infinite", None), ("CursorRelative", 0))]
        else:
            assert ranges == []  # the hand, the plots and the legend keep the viewer's default (latest at)
    defaults = [c for c in _chunks(written, "Points2D:radii", static=False, store=RrdReader(written).blueprints()[0])]
    assert len(defaults) == 2 and all(c.entity_path.endswith("/defaults") for c in defaults)  # per 2-D view
    assert all(c.to_record_batch().column("Points2D:radii").to_pylist() == [[pytest.approx(recording._POINT_RADIUS)]]
               for c in defaults)


def test_blueprint_holds_the_time_range_for_every_goal(tmp_path):
    """With several goals (tabs), each goal's variant panels get the range; so does the view of a run with no
    goal."""
    two = [_problem(), {**_problem(), "goal": 1}]
    plans, paths = _tables()
    for problems, variants in ((two, plans.iloc[:0]), (two, plans), ([], plans.iloc[:0])):
        path = write_recording(tmp_path / "recording.rrd", problems, variants,
                               paths if len(variants) else paths.iloc[:0])
        spatial = [r for cls, r in _ranges_by_view(path).values() if cls == "2D"]
        # a panel per variant in each goal's tab; without plans one per goal (or one for the whole world)
        assert len(spatial) == max(1, len(problems)) * max(1, variants["variant"].nunique())
        assert all(r == [(TIMELINE, ("Infinite", None), ("CursorRelative", 0))] for r in spatial)


MORE_SEEDS = {("H-CRITIC", 3): ["success", "collision"], ("H-CRITIC", 4): ["drop"], ("H-CRITIC", 7): ["success"],
              ("MC-DROPOUT", 5): ["missed_goal", "success", "limit"]}


def _with_detail(plan_id: str, poses: pd.DataFrame, tree: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The poses and tree of :func:`_detail`, moved to another plan."""
    variant, _, seed = plan_id.split("/")
    ids = {"plan_id": plan_id, "variant": variant, "plan_seed": int(seed[1:])}
    return poses.assign(**ids), tree.assign(**ids)


def test_each_panel_shows_one_plan_and_hides_the_others_and_the_tree(tmp_path):
    """A variant's panel shows its plan with detail (here H-CRITIC s4, not its lowest seed) and that plan's rollouts;
    its other plans and every tree are in the recording and in the panel's contents, but hidden by the blueprint."""
    plans, paths = _tables(outcomes=MORE_SEEDS)
    poses, tree = _with_detail("H-CRITIC/g0/s4", *_detail())
    path = write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths, hand_poses=poses, tree=tree)
    entities = set(recording_summary(path)["entity_paths"])
    panels = {v["name"]: v for v in blueprint_views(path) if v["class"] == "2D"}
    hcritic = panels["H-CRITIC"]
    assert hcritic["hidden"] == sorted([plan_root(0, "H-CRITIC", 3), plan_root(0, "H-CRITIC", 7),
                                        tree_entity(0, "H-CRITIC", 4)])
    assert all(e in entities for e in (plan_entity(0, "H-CRITIC", 3), lines_entity(0, "H-CRITIC", 7),
                                       tree_entity(0, "H-CRITIC", 4)))  # hidden, not left out
    shown = plan_root(0, "H-CRITIC", 4)
    assert not any(h.startswith(shown + "/") or h == shown for h in hcritic["hidden"] if h != f"{shown}/tree")
    assert panels["MC-DROPOUT"]["hidden"] == []  # its one plan, no tree
    # without a plan with detail in a variant its lowest drawn seed is shown
    plans2, paths2 = _tables(outcomes=MORE_SEEDS)
    poses2, tree2 = _with_detail("MC-DROPOUT/g0/s5", *_detail())
    path2 = write_recording(tmp_path / "other.rrd", [_problem()], plans2, paths2, hand_poses=poses2, tree=tree2)
    panels2 = {v["name"]: v for v in blueprint_views(path2) if v["class"] == "2D"}
    assert panels2["H-CRITIC"]["hidden"] == [plan_root(0, "H-CRITIC", 4), plan_root(0, "H-CRITIC", 7)]
    assert panels2["MC-DROPOUT"]["hidden"] == [tree_entity(0, "MC-DROPOUT", 5)]


def test_panels_frame_the_paths_goal_and_start(tmp_path):
    plans, paths = _tables()
    path = write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths)
    problem = _problem()
    xy = paths[["x_mm", "y_mm"]].to_numpy()
    points = np.vstack([xy, [problem["start"]], np.array(problem["goal_center"]) + problem["success_radius"],
                        np.array(problem["goal_center"]) - problem["success_radius"]])
    for v in (v for v in blueprint_views(path) if v["class"] == "2D"):
        (x0, x1), (y0, y1) = v["bounds"]["x_range"], v["bounds"]["y_range"]
        # the view's own coordinates: /world/g0 flips y, so the plane's y is the view's -y
        assert x0 < points[:, 0].min() and x1 > points[:, 0].max(), v["name"]
        assert y0 < -points[:, 1].max() and y1 > -points[:, 1].min(), v["name"]
        assert x1 - x0 < 60.0  # framed on the paths, not the whole workspace (50 mm) with the obstacles around it


def test_the_3d_view_is_framed_on_one_hand_and_the_series_follow_its_plan(tmp_path):
    """Two hands (H-CRITIC s3, MC-DROPOUT s5): the 3-D view's eye looks at the first from close by, the second is
    hidden in it; the loads, actions and errors show the first hand's plan, the other's hidden in the same views."""
    plans, paths = _tables()
    poses, tree = _detail()
    poses2, _ = _with_detail("MC-DROPOUT/g0/s5", poses, tree)
    path = write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths,
                           hand_poses=pd.concat([poses, poses2], ignore_index=True), tree=tree)
    assert recording_summary(path)["hands"] == 2
    views = blueprint_views(path)
    [hand] = [v for v in views if v["class"] == "3D"]
    assert hand["name"] == "hand (3-D): H-CRITIC s3 rollout 0"
    assert hand["hidden"] == [hand_entity(0, "MC-DROPOUT", 5, 0)]
    x, y = hand_offset(0, 2)
    target = [x + HAND_LOOK_MM[0], y + HAND_LOOK_MM[1], HAND_LOOK_MM[2]]
    assert hand["eye"]["look_target"] == pytest.approx(target) and hand["eye"]["eye_up"] == [0.0, 1.0, 0.0]
    distance = math.dist(hand["eye"]["position"], target)
    assert 100.0 < distance < 300.0  # one hand (some 200 mm tall) fills the view; its neighbours stand 200 mm away
    series = {v["origin"]: v for v in views if v["class"] == "TimeSeries"}
    for kind, origin in (("loads", "/loads/g0"), ("actions", "/actions/g0"), ("errors", "/errors")):
        assert series[origin]["hidden"] == [series_root(kind, 0, "MC-DROPOUT", 5)], kind
        assert series[origin]["name"].startswith("H-CRITIC s3: ")
    assert series["/planner"]["hidden"] == []  # every plan's best cost


def test_the_workspace_is_one_image_of_its_cells_and_the_legend_names_the_variants(written):
    mask, x0, y0, cell = workspace_mask(_problem()["workspace"])
    [chunk] = [c for c in _chunks(written, "Image:buffer", static=True) if c.entity_path == "/world/g0/workspace"]
    batch = chunk.to_record_batch()
    pixels = np.array(batch.column("Image:buffer").to_pylist()[0][0], dtype=np.uint8).reshape(*mask.shape, 3)
    assert (pixels[mask] == recording.WORKSPACE_COLOR).all() and (pixels[~mask] == 255).all()
    for component, expected in (("Transform3D:translation", [x0, y0, 0.0]), ("Transform3D:scale", [cell, cell, 1.0])):
        [chunk] = [c for c in _chunks(written, component, static=True) if c.entity_path == "/world/g0/workspace"]
        assert chunk.to_record_batch().column(component).to_pylist()[0] == [expected]
    [legend] = [c for c in _chunks(written, "TextDocument:text", static=True) if c.entity_path == "/legend"]
    text = legend.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    assert "H-CRITIC **blue**, MC-DROPOUT **orange**" in text and "hidden" in text.lower()


def test_rerun_cli_verifies(written):
    cmd = replay_command(written)
    assert cmd[-1] == str(written)
    done = subprocess.run([cmd[0], "rrd", "verify", str(written)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    plans, paths = _tables()
    target = tmp_path / "recording.rrd"
    calls = 0
    real = recording._log_rollouts

    def flaky(*args, **kwargs):
        nonlocal calls
        calls += 1
        if calls == 2:  # after the first plan's rollouts were logged
            raise RuntimeError("killed midway")
        return real(*args, **kwargs)

    monkeypatch.setattr(recording, "_log_rollouts", flaky)
    with pytest.raises(RuntimeError, match="killed midway"):
        write_recording(target, [_problem()], plans, paths)
    assert calls == 2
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
    assert plan_entity(1, "H-CRITIC", 0) == "/world/g1/H-CRITIC/seed0/plan"
    assert plan_entity(0, "a/b c", 2) == "/world/g0/a\\/b\\ c/seed2/plan"  # one part, not three
    assert rollout_entity(0, "a/b c", 2, 7) == "/world/g0/a\\/b\\ c/seed2/rollout7"
    assert series_root("errors", 0, "MC-DROPOUT", 4) == "/errors/g0/MC-DROPOUT/seed4"
    assert hand_entity(2, "H-CRITIC", 1, 0) == "/hand/g2/H-CRITIC/seed1/rollout0"
    assert tree_entity(0, "STANDARD", 3) == "/world/g0/STANDARD/seed3/tree"
    with pytest.raises(ValueError, match="unknown series kind"):
        series_root("critic", 0, "STANDARD", 0)


def test_thinning_keeps_every_kth_step_and_the_last():
    assert list(thinned(10, max_points=10)) == list(range(10))  # short paths are kept whole
    assert list(thinned(25, max_points=10)) == [0, 3, 6, 9, 12, 15, 18, 21, 24]
    assert list(thinned(26, max_points=10)) == [0, 3, 6, 9, 12, 15, 18, 21, 24, 25]  # the last step is always kept
    assert list(thinned(1)) == [0] and len(thinned(0)) == 0
    for n in (1, 63, 64, 65, 300, 10_000):
        keep = thinned(n)
        assert keep[0] == 0 and keep[-1] == n - 1 and len(keep) <= STEP_MAX_POINTS + 1
        assert len(set(np.diff(keep[:-1]).tolist())) <= 1  # evenly spaced but for the last one
    with pytest.raises(ValueError, match="max_points"):
        thinned(5, max_points=0)


def _file_and_points(tmp_path, n_steps: int) -> tuple[int, dict, list[int]]:
    """The file size, the summary and the lengths of the rollouts' whole lines of a run with ``n_steps``."""
    plans, paths = _tables(n_steps)
    path = write_recording(tmp_path / f"n{n_steps}.rrd", [_problem()], plans, paths)
    lines = [len(line) for c in _chunks(path, "LineStrips2D:strips", static=True)
             if c.entity_path.endswith("/lines")
             for line in c.to_record_batch().column("LineStrips2D:strips").to_pylist()[0]]
    return path.stat().st_size, recording_summary(path), lines


def test_a_rollout_costs_at_most_linear_points_in_its_length(tmp_path):
    """What was O(n * 32) per rollout of n steps (a trail strip per step) is now at most O(n) and bounded:
    between
    n=50 and n=400 the points logged on the timeline grow less than n does and the file far less than n * 32."""
    size_50, short, lines_50 = _file_and_points(tmp_path, 50)
    size_400, long, lines_400 = _file_and_points(tmp_path, 400)
    # whole lines of short rollouts are kept whole (rollout k ends k early)
    assert sorted(lines_50) == [48, 48, 49, 49, 50, 50]
    assert len(lines_400) == 6 and all(line <= STRIP_MAX_POINTS + 1 for line in lines_400)
    rollouts, plans = short["rollouts"], short["plans"]
    assert (rollouts, plans) == (long["rollouts"], long["plans"]) == (6, 2)
    # n = 50 <= STEP_MAX_POINTS: every step is logged, one point per step of each plan and rollout (O(n), not
    # O(n * 32)); rollout k ends k steps early
    assert short["step_points"] == plans * 50 + 2 * (50 + 49 + 48)
    # n = 400: thinned to at most STEP_MAX_POINTS + 1 steps (+ each rollout's last step) per plan
    assert long["step_points"] <= (plans + rollouts) * (STEP_MAX_POINTS + 1 + 3)
    assert long["step_points"] < 8 * short["step_points"]
    # a trail strip of up to 32 points per step would add about n * 33 * 8 bytes per rollout: 6 * 350 * 264 bytes
    # (550 kB) between the two; the planned paths and the critic (not thinned) grow by about 2 * 350 * 24 bytes
    assert size_400 - size_50 < 60_000
    assert size_400 < 2 * size_50


def test_a_default_profile_run_fits_the_commit_limit(tmp_path):
    """140 plans (7 variants x 20 seeds) x 10 rollouts of 300 steps, with the 3-D hand of 7 rollouts and the trees
    (3,300 nodes) of 7 plans (a default-profile horseshoe run) stays under the issue's 20 MB."""
    assert COMMIT_LIMIT_BYTES == 20 * 2**20
    n, plans, paths, poses, trees = 300, [], [], [], []
    t = np.arange(n)
    one_pose, _ = _detail(n)
    for v in range(7):
        variant = f"V{v}"
        for seed in range(20):
            plan_id = f"{variant}/g0/s{seed}"
            plans.append({**_plan(variant, seed, "solved", 1.0, 40.0, n), "plan_id": plan_id})
            ids = {"plan_id": plan_id, "variant": variant, "goal": 0, "plan_seed": seed}
            paths.append(pd.DataFrame({**ids, "step": t, "kind": "plan", "rollout": -1, "x_mm": 0.1 * t,
                                       "y_mm": -0.1 * t, "critic": 0.01 * t, "outcome": "", "load_left_n": 4.0,
                                       "load_right_n": 4.5, "u_left": 0.5, "u_right": -0.5, "actual_mm": math.nan}))
            for k in range(10):
                wobble = np.random.default_rng(seed * 10 + k).normal(0.0, 0.05, (2, n)).cumsum(axis=1)
                paths.append(pd.DataFrame({**ids, "step": t, "kind": "rollout", "rollout": k,
                                           "x_mm": 0.1 * t + wobble[0], "y_mm": -0.1 * t + wobble[1],
                                           "critic": math.nan, "outcome": "success" if k % 3 else "collision",
                                           "load_left_n": 4.0 + wobble[0], "load_right_n": 4.0 + wobble[1],
                                           "u_left": math.nan, "u_right": math.nan, "actual_mm": 0.3 + 0.0 * t}))
            if seed == 0:
                poses.append(one_pose.assign(**ids))
                rng = np.random.default_rng(v)
                m = 3300
                trees.append(pd.DataFrame({**ids, "node": np.arange(m), "parent": np.r_[-1, rng.integers(0, np.arange(
                    1, m))], "x_mm": rng.normal(0, 10, m), "y_mm": rng.normal(-60, 10, m), "cost": rng.random(m)}))
    path = write_recording(tmp_path / "recording.rrd", [_problem()], PLANS.frame(plans),
                           pd.concat(paths, ignore_index=True)[list(PATHS.names)],
                           hand_poses=pd.concat(poses, ignore_index=True)[list(HAND_POSES.names)],
                           tree=pd.concat(trees, ignore_index=True)[list(TREE.names)])
    summary = recording_summary(path)
    assert (summary["plans"], summary["rollouts"], summary["hands"]) == (140, 1400, 7)
    print(f"default-profile-sized recording: {path.stat().st_size / 2**20:.1f} MB")
    assert path.stat().st_size < COMMIT_LIMIT_BYTES * 0.8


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


def _detail(n_steps: int = N_STEPS) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Hand poses for rollout 0 of H-CRITIC seed 3 (a padded hand closing its fingers) and a tree of 5 nodes."""
    ids = {"plan_id": "H-CRITIC/g0/s3", "variant": "H-CRITIC", "goal": 0, "plan_seed": 3}
    t = np.arange(n_steps)
    x, y = _rollout_xy(0, t, n_steps)
    geometry = {"pivot_x_mm": 35.0, "proximal_length_mm": 75.0, "distal_length_mm": 55.0, "link_radius_mm": 7.0,
                "object_radius_mm": 12.5, "object_length_mm": 30.0, "palm_pad": 1.0, "pad_radius_mm": 30.0,
                "pad_face_mm": -87.5, "palm_face_mm": -52.0, "palm_half_width_mm": 8.0}
    poses = HAND_POSES.frame([{**ids, "rollout": 0, "step": int(s), "q_left_proximal": 0.1 + 0.01 * s,
                               "q_left_distal": 0.2, "q_right_proximal": 0.1, "q_right_distal": 0.2 + 0.01 * s,
                               "object_x_mm": x[s], "object_y_mm": y[s], "object_angle_rad": 0.05 * s,
                               "pad_mm": 0.1 * s, **geometry} for s in t])
    tree = TREE.frame([{**ids, "node": i, "parent": p, "x_mm": float(i), "y_mm": -55.0 - i, "cost": c}
                       for i, (p, c) in enumerate([(-1, 0.0), (0, 1.0), (0, 3.0), (1, 2.0), (3, 5.0)])])
    return poses, tree


def test_the_hand_is_drawn_in_3d_from_the_recorded_poses(tmp_path):
    plans, paths = _tables()
    poses, tree = _detail()
    path = write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths, hand_poses=poses, tree=tree)
    summary = recording_summary(path)
    root = hand_entity(0, "H-CRITIC", 3, 0)
    assert summary["hands"] == 1 and summary["hand_steps"] == N_STEPS  # every step, not thinned
    for part in ("fingers", "object", "object/mark", "palm/base", "palm/pad", "label"):
        assert f"{root}/{part}" in summary["entity_paths"], part
    [fingers] = [c for c in _chunks(path, "Capsules3D:translations", static=False)
                 if c.entity_path.endswith("fingers")]
    got = np.array(fingers.to_record_batch().column("Capsules3D:translations").to_pylist())  # (step, link, xyz)
    starts, _, _ = finger_capsules(poses[["q_left_proximal", "q_left_distal", "q_right_proximal",
                                          "q_right_distal"]].to_numpy(), 35.0, 75.0, 55.0)
    assert got.shape == (N_STEPS, 4, 3) and np.allclose(got, starts, atol=1e-4)
    [obj] = [c for c in _chunks(path, "Cylinders3D:centers", static=False) if c.entity_path == f"{root}/object"]
    centers = np.array(obj.to_record_batch().column("Cylinders3D:centers").to_pylist())[:, 0]
    assert np.allclose(centers[:, :2], poses[["object_x_mm", "object_y_mm"]].to_numpy(), atol=1e-4)
    # the blueprint features the plan with detail: its series, its hand; the tree joins each node to its parent
    views = list(_views(path).values())
    [errors] = [v for v in views if v["origin"] == "/errors"]
    assert errors["contents"] == ["/errors/g0/H-CRITIC/seed3/**"]
    [strips] = [c for c in _chunks(path, "LineStrips2D:strips", static=True)
                if c.entity_path == tree_entity(0, "H-CRITIC", 3)]
    lines = strips.to_record_batch().column("LineStrips2D:strips").to_pylist()[0]
    assert len(lines) == 4 and lines[3] == [[3.0, -58.0], [4.0, -59.0]]  # node 4 from its parent 3
    [colors] = [c for c in _chunks(path, "LineStrips2D:colors", static=True)
                if c.entity_path == tree_entity(0, "H-CRITIC", 3)]
    rgba = colors.to_record_batch().column("LineStrips2D:colors").to_pylist()[0]
    assert [c & 0xFF for c in rgba] == [recording.TREE_ALPHA] * 4
    assert len(set(rgba)) == 4  # four costs, four colours


def test_a_tree_or_poses_of_an_unknown_plan_are_refused(tmp_path):
    plans, paths = _tables()
    poses, tree = _detail()
    with pytest.raises(ValueError, match="tree refer to plans"):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths, tree=tree.assign(plan_id="x"))
    with pytest.raises(ValueError, match="hand_poses refer to plans"):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths, hand_poses=poses.assign(plan_id="x"))
    with pytest.raises(ValueError, match="parent node"):
        write_recording(tmp_path / "recording.rrd", [_problem()], plans, paths, tree=tree.assign(parent=9))
    assert list(tmp_path.iterdir()) == []
