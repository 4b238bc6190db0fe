from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_reachability import _dataset

from bench_critic.data.store import Dataset
from bench_critic.experiments.planning import build_problems, cells
from bench_critic.planning.layouts import Pose, inside_workspace, keeps_mouth_rule, mouth_offset_deg
from bench_critic.planning.problem import ProblemError, Workspace
from bench_critic.planning.reachability import goal_reachability
from bench_critic.reports.family import (
    clustered_bootstrap_ci,
    family_comparison,
    family_markdown,
    layout_differences,
    paired_tost,
)
from bench_critic.scenario import PROFILES, ProfileNotDefined, ScenarioError, load_scenario
from bench_critic.seeding import generator

from conftest import SCENARIOS

RESULTS = Path(__file__).resolve().parents[1] / "results"
FAMILY = SCENARIOS / "horseshoe_family.yaml"
FIVE_FAMILY = SCENARIOS / "five_goals_family.yaml"


def committed_data(study: str, visits: int = 20) -> Dataset:
    """A dataset whose workspace estimate is the committed default run's, from the same start."""
    problem = json.loads((RESULTS / study / "default" / "problem.json").read_text())["problems"][0]
    w = problem["workspace"]
    ws = Workspace(w["x0"], w["y0"], w["cell_mm"], np.array(w["mask"], dtype=bool))
    return _dataset(problem["start"], np.repeat(ws.cell_centres(), visits, axis=0))


def family(path: Path = FAMILY, **fields) -> object:
    return load_scenario(path, "default", overrides={"planning": {"family": fields}} if fields else None)


@pytest.fixture(scope="module")
def horseshoe_data() -> Dataset:
    return committed_data("horseshoe")


@pytest.fixture(scope="module")
def layouts(horseshoe_data):
    return build_problems(family(), horseshoe_data)


# ------------------------------------------------------------------ the horseshoe family
def test_the_family_has_its_layouts_each_a_goal_of_its_own(layouts):
    sc = family()
    assert sc.planning.family.layouts >= 10
    assert [p.extras["layout"] for p in layouts] == list(range(sc.planning.family.layouts))
    assert len({tuple(np.round(p.goal_center, 6)) for p in layouts}) == len(layouts)
    assert len({round(p.extras["rotation_deg"], 6) for p in layouts}) == len(layouts)
    assert [p.spec(g)["layout"] for g, p in enumerate(layouts)] == list(range(len(layouts)))


def test_layouts_are_seeded(layouts, horseshoe_data):
    again = build_problems(family(), horseshoe_data)
    assert [p.spec(g) for g, p in enumerate(again)] == [p.spec(g) for g, p in enumerate(layouts)]
    fewer = build_problems(family(layouts=3), horseshoe_data)  # each layout draws from its own stream
    assert [p.spec(g) for g, p in enumerate(fewer)] == [p.spec(g) for g, p in enumerate(layouts[:3])]
    other = build_problems(family(seed=1, layouts=3), horseshoe_data)
    assert all(not np.allclose(a.goal_center, b.goal_center) for a, b in zip(other, layouts, strict=False))


def test_each_layout_is_a_rigid_transform_of_the_shipped_one(layouts):
    shipped = family().planning.goals[0]
    h = shipped.obstacles[0].horseshoe
    ring = shipped.obstacles[0].build().vertices
    for p in layouts:
        moved = p.obstacles[0].vertices
        pose = Pose(tuple(shipped.center), tuple(p.goal_center), p.extras["rotation_deg"])
        np.testing.assert_allclose(moved, pose.apply(ring), atol=1e-9)
        # distances between the goal and every point of the horseshoe, and within the horseshoe, are the shipped ones
        np.testing.assert_allclose(np.linalg.norm(moved - p.goal_center, axis=1),
                                   np.linalg.norm(ring - np.asarray(shipped.center), axis=1), atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(moved[:, None] - moved[None], axis=-1),
                                   np.linalg.norm(ring[:, None] - ring[None], axis=-1), atol=1e-9)
        assert (p.goal_radius, p.success_radius) == (shipped.radius, shipped.success_radius)
        np.testing.assert_allclose(np.asarray(p.extras["shift_mm"]), p.goal_center - np.asarray(h.center), atol=1e-9)


def _line_hits(problem) -> bool:
    """Whether the straight line from the start to the goal's centre runs into an obstacle."""
    t = np.linspace(0.0, 1.0, 400)[:, None]
    line = problem.start[:2] + t * (problem.goal_center - problem.start[:2])
    return bool((problem.obstacles[0].signed_distance(line) < 0).any())


def test_each_layout_lies_in_the_workspace_is_reachable_and_keeps_the_shipped_mouth_rule(layouts, horseshoe_data):
    sc = family()
    rule = sc.planning.family.mouth_offset_deg
    shipped = build_problems(load_scenario(SCENARIOS / "horseshoe.yaml", "default"), horseshoe_data)[0]
    start = shipped.start[:2]
    # The shipped layout: its mouth opens ~101 degrees from the bearing to the start, so the straight line from the
    # grasp runs into the wall; the family's rule holds for it.
    assert mouth_offset_deg(sc.planning.goals[0].obstacles[0].horseshoe, start) == pytest.approx(100.8, abs=0.5)
    assert keeps_mouth_rule(sc.planning.goals[0], start, rule) and _line_hits(shipped)
    for g, p in enumerate(layouts):
        assert inside_workspace(sc.planning.goals[0], p.workspace) is True  # the shipped one fits, and so does p:
        assert p.workspace.contains(p.obstacles[0].vertices).all()
        ring = p.goal_center + p.success_radius * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        assert p.workspace.contains(ring).all()
        assert goal_reachability(p).reachable
        direction = (100.0 + p.extras["rotation_deg"]) % 360.0
        bearing = np.degrees(np.arctan2(*(start - p.goal_center)[::-1]))
        offset = abs((direction - bearing + 180.0) % 360.0 - 180.0)
        assert rule[0] <= offset <= rule[1]
        assert _line_hits(p), f"layout {g}: the straight line from the start reaches the goal"


def test_a_workspace_too_small_for_the_layouts_is_refused_naming_the_field():
    x, y = np.meshgrid(np.arange(-6.0, 6.0, 0.5), np.arange(-104.0, -92.0, 0.5))
    small = _dataset([0.0, -98.0], np.repeat(np.stack([x.ravel(), y.ravel()], axis=1), 25, axis=0))
    with pytest.raises(ProblemError) as err:
        build_problems(family(max_tries=50), small)
    message = str(err.value)
    assert "scenario 'horseshoe_family': planning.family: layout 0 found no fit in 50 draws" in message
    assert "50 outside the workspace estimate" in message and "planning.family.layouts" in message


def test_a_mouth_rule_the_shipped_layout_breaks_is_refused(horseshoe_data):
    with pytest.raises(ProblemError, match=r"planning\.family\.mouth_offset_deg: the shipped layout breaks"):
        build_problems(family(mouth_offset_deg=[120.0, 180.0]), horseshoe_data)


@pytest.mark.parametrize(("fields", "expected"), [
    ({"rotation_deg": [10.0, -10.0]}, "rotation_deg: low (10.0) above high (-10.0)"),
    ({"region": [[5.0, -80.0], [0.0, -90.0]]}, "region: expected"),
    ({"mouth_offset_deg": [90.0, 200.0]}, "mouth_offset_deg: expected 0 <= low <= high <= 180"),
    ({"layouts": 0}, "planning.family.layouts"),
    ({"layuots": 3}, "planning.family.layuots: unknown field"),
])
def test_a_bad_family_section_names_the_field(fields, expected):
    with pytest.raises(ScenarioError, match="planning.family") as err:
        family(**fields)
    assert expected in str(err.value)


def test_the_mouth_rule_needs_a_horseshoe():
    with pytest.raises(ScenarioError, match="mouth rule needs a horseshoe"):
        family(FIVE_FAMILY, mouth_offset_deg=[70.0, 180.0])


def test_a_region_keeps_the_layouts_in_it(horseshoe_data):
    box = [[8.0, -100.0], [20.0, -86.0]]
    for p in build_problems(family(region=box, layouts=3), horseshoe_data):
        assert 8.0 - 0.5 <= p.goal_center[0] <= 20.0 + 0.5 and -100.5 <= p.goal_center[1] <= -85.5
    with pytest.raises(ProblemError, match=r"planning\.family\.region: no cell"):
        build_problems(family(region=[[100.0, 0.0], [110.0, 10.0]]), horseshoe_data)


# ------------------------------------------------------------------ the five-goals family
def test_the_five_goals_family_draws_fresh_goals_per_layout_and_the_single_draw_is_unchanged():
    data = committed_data("five_goals")
    # Without a family the goals are the committed run's, drawn as before.
    single = build_problems(load_scenario(SCENARIOS / "five_goals.yaml", "default"), data)
    committed = json.loads((RESULTS / "five_goals" / "default" / "problem.json").read_text())["problems"]
    assert [p.spec(g)["goal_center"] for g, p in enumerate(single)] == [c["goal_center"] for c in committed]
    assert [p.spec(g)["obstacles"] for g, p in enumerate(single)] == [c["obstacles"] for c in committed]
    sc = family(FIVE_FAMILY, layouts=4)
    spec = sc.planning.random_goals
    problems = build_problems(sc, data)
    assert [p.extras["layout"] for p in problems] == [k for k in range(4) for _ in range(spec.count)]
    draws = [frozenset(tuple(p.goal_center) for p in problems if p.extras["layout"] == k) for k in range(4)]
    assert len(set(draws)) == 4 and frozenset(tuple(p.goal_center) for p in single) not in draws
    for k in range(4):
        mine = [p for p in problems if p.extras["layout"] == k]
        centres = np.array([p.goal_center for p in mine])
        assert min(np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1:]) >= \
            2 * spec.success_radius
        for p in mine:
            assert len(p.obstacles) == spec.obstacles and goal_reachability(p).reachable
            ring = p.goal_center + p.goal_radius * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
            assert p.workspace.contains(ring).all()
    assert [p.spec(g) for g, p in enumerate(build_problems(sc, data))] == [p.spec(g) for g, p in enumerate(problems)]


# ------------------------------------------------------------------ cells and pairs
@pytest.mark.parametrize(("path", "least"), [(FAMILY, 200), (FIVE_FAMILY, 100)])
def test_cells_pair_every_layouts_plans_by_seed_with_enough_pairs(path, least, tmp_path):
    sc = load_scenario(path, "default")
    cfg = sc.planning
    per_layout = len(cfg.goals) + (cfg.random_goals.count if cfg.random_goals else 0)
    n_goals = cfg.family.layouts * per_layout
    todo = cells(sc, n_goals)
    assert len({c.plan_id for c in todo}) == len(todo)
    by_variant = {v.name: {(c.goal // per_layout, c.goal, c.seed) for c in todo if c.variant == v.name}
                  for v in cfg.variants}
    keys = next(iter(by_variant.values()))
    assert all(k == keys for k in by_variant.values())  # every variant plans every (layout, goal, seed)
    assert {layout for layout, _, _ in keys} == set(range(cfg.family.layouts))
    assert len(keys) >= least  # pairs per arm against STANDARD
    quick = load_scenario(path, "quick")
    assert quick.planning.family.layouts * quick.planning.seeds <= 3


# ------------------------------------------------------------------ the statistics over a family
def synthetic(rates: dict[str, np.ndarray], rollouts: int = 10) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Plans and rollouts tables for variants whose plan success rates are ``rates[v]`` of shape (layouts, seeds)."""
    plans, rolls = [], []
    n_layouts, n_seeds = next(iter(rates.values())).shape
    for v, r in rates.items():
        for layout in range(n_layouts):
            for s in range(n_seeds):
                pid = f"{v}/g{layout}/s{s}"
                plans.append({"plan_id": pid, "variant": v, "goal": layout, "plan_seed": s, "status": "solved"})
                k = int(round(np.clip(r[layout, s], 0, 1) * rollouts))
                rolls += [{"plan_id": pid, "variant": v, "goal": layout, "plan_seed": s, "rollout": i,
                           "success": i < k} for i in range(rollouts)]
    return pd.DataFrame(plans), pd.DataFrame(rolls), {g: g for g in range(n_layouts)}


def test_a_clearly_better_arm_is_better_and_an_equal_one_equivalent():
    rng = generator(0, "test-family")
    base = rng.uniform(0.1, 0.3, size=(10, 20))
    rates = {"STANDARD": base, "BETTER": base + 0.5 + rng.normal(0, 0.1, base.shape),
             "SAME": base + rng.choice([-0.1, 0.0, 0.1], size=base.shape), "WORSE": np.zeros_like(base)}
    table = family_comparison(*synthetic(rates)).set_index("variant")
    assert table.loc["BETTER", "verdict"] == "better" and table.loc["BETTER", "ci_low_pts"] > 30
    assert table.loc["BETTER", "p_value"] == pytest.approx(2 / 2**10)  # exact: only all-positive layouts as extreme
    assert table.loc["SAME", "verdict"] == "equivalent" and abs(table.loc["SAME", "diff_pts"]) < 3
    assert -10 < table.loc["SAME", "tost_ci_low_pts"] < table.loc["SAME", "tost_ci_high_pts"] < 10
    assert table.loc["WORSE", "verdict"] == "worse"
    assert (table["n_pairs"] == 200).all() and (table["n_layouts"] == 10).all()
    assert not np.isfinite(table["pairs_needed"]).any()  # decided rows need no more pairs


def test_a_layout_dependent_difference_is_undecided_with_the_pairs_it_needs_and_its_spread_shown():
    rng = generator(1, "test-family")
    base = np.full((6, 10), 0.4)
    sign = np.repeat([[1.0], [-1.0]], 3, axis=0)  # three layouts much better, three much worse
    rates = {"STANDARD": base, "MIXED": base + 0.12 + 0.3 * sign + rng.normal(0, 0.05, base.shape)}
    plans, rollouts, layouts = synthetic(rates)
    row = family_comparison(plans, rollouts, layouts).iloc[0]
    assert row["verdict"] == "undecided"
    assert row["pairs_needed"] > row["n_pairs"] and row["pairs_needed"] % 10 == 0  # whole layouts of 10 pairs
    assert row["layouts_better"] == 3 and row["layouts_worse"] == 3
    assert row["tau_pts"] > 25 and row["heterogeneity_p"] < 1e-6 and row["icc"] > 0.8
    # Taken as independent, the 60 pairs look decided: the clustered interval is the honest one, and much wider.
    assert row["p_pairs"] < 0.05 < row["p_value"]
    assert row["ci_high_pts"] - row["ci_low_pts"] > 2 * (row["pairs_ci_high_pts"] - row["pairs_ci_low_pts"])
    per_layout = layout_differences(plans, rollouts, layouts)
    assert len(per_layout) == 6 and (per_layout["n_pairs"] == 10).all()
    assert sorted(np.sign(per_layout["diff_pts"])) == [-1, -1, -1, 1, 1, 1]
    text = "\n".join(family_markdown(family_comparison(plans, rollouts, layouts), per_layout))
    assert "## Across layouts" in text and "| MIXED | 6 | 60 |" in text and "undecided" in text


def test_the_clustered_bootstrap_resamples_layouts_then_pairs():
    values = np.repeat([0.0, 10.0], 50)
    layouts = np.repeat([0, 1], 50)
    mean, lo, hi = clustered_bootstrap_ci(values, layouts, seed=3)
    assert mean == 5.0 and lo == 0.0 and hi == 10.0  # two layouts: a replicate may draw either one twice
    assert clustered_bootstrap_ci(values, layouts, seed=3) == (mean, lo, hi)  # seeded
    same = clustered_bootstrap_ci(np.full(40, 2.0), np.repeat(np.arange(4), 10))
    assert same == (2.0, 2.0, 2.0)
    assert np.isnan(clustered_bootstrap_ci([1.0, 2.0], [0, 0])[1])  # one layout: no interval
    with pytest.raises(ValueError, match="cluster labels"):
        clustered_bootstrap_ci([1.0, 2.0], [0])


def test_the_paired_tost():
    close = np.r_[np.full(15, 1.0), np.full(15, -1.0)]
    t = paired_tost(close, 10.0)
    assert t["equivalent"] and t["p"] < 1e-6 and -10 < t["ci_low"] < t["ci_high"] < 10 and t["df"] == 29
    wide = np.r_[np.full(3, 30.0), np.full(3, -20.0)]
    assert not paired_tost(wide, 10.0)["equivalent"]
    assert paired_tost(np.full(5, 12.0), 10.0)["equivalent"] is False
    assert paired_tost(np.zeros(6), 10.0)["equivalent"] is False  # no spread: nothing shown, however close
    assert np.isnan(paired_tost([3.0], 10.0)["p"])
    # Layout means that vary less than their pairs' noise predicts: the floor keeps the interval honest.
    assert paired_tost(close, 10.0)["equivalent"] and not paired_tost(close, 10.0, min_se=8.0)["equivalent"]
    assert paired_tost(close, 10.0, min_se=8.0)["ci_high"] > 10.0


# ------------------------------------------------------------------ shipped scenarios unchanged
# The committed default results made from the files as they stand (the others predate later schema changes).
COMMITTED_AS_IS = ["horseshoe", "duration_match", "five_goals_ablation_walltime", "plan_ranking", "planner_rrt",
                   "planner_sst", "planners_five_goals", "planners_five_goals_rrt", "planners_five_goals_sst"]


@pytest.mark.parametrize("study", COMMITTED_AS_IS)
def test_a_shipped_scenario_without_a_family_keeps_its_committed_hash(study):
    manifest = json.loads((RESULTS / study / "default" / "manifest.json").read_text())
    assert load_scenario(SCENARIOS / f"{study}.yaml", "default").digest() == manifest["hash"]


def test_no_scenario_without_a_family_dumps_one():
    for path in sorted(SCENARIOS.glob("*.yaml")):
        for profile in PROFILES:
            try:
                sc = load_scenario(path, profile)
            except ProfileNotDefined:
                continue
            if sc.planning is not None and sc.planning.family is None:
                assert "family" not in sc.model_dump(mode="json")["planning"], path.name


def test_a_family_runs_report_has_its_verdict_section_and_tables(tmp_path):
    from test_reports_planning import _run_dir

    from bench_critic.reports.planning import write_planning_report

    plain = _run_dir(tmp_path / "plain")
    assert "Across layouts" not in write_planning_report(plain) and not (plain / "family.csv").exists()
    run = _run_dir(tmp_path / "family")
    problems = json.loads((run / "problem.json").read_text())["problems"]
    (run / "problem.json").write_text(json.dumps({"problems": [{**p, "layout": p["goal"]} for p in problems]}))
    text = write_planning_report(run)
    assert "## Across layouts" in text and "| H-CRITIC | 2 | 4 |" in text
    table = pd.read_csv(run / "family.csv")
    assert table["verdict"].tolist() == ["undecided"] and table["n_layouts"].tolist() == [2]
    assert sorted(pd.read_csv(run / "family_layouts.csv")["layout"]) == [0, 1]
    assert (run / "family.tex").exists() and (run / "family_layouts.parquet").exists()
