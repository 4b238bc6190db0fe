"""Execution modes (``planning.execution``): open loop as it always was, and replanning from the observed state --
on a toy system whose real dynamics drift away from its model (a known answer), and on the simulated hand."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench_critic.evaluation.execution import Trial, remaining_segments, replan, replanning_rollout
from bench_critic.evaluation.modes import EXECUTIONS, OpenLoopConfig, ReplanConfig
from bench_critic.evaluation.rollouts import outcome_of, roll_out
from bench_critic.experiments.planning import planning_setup
from bench_critic.hand.hand import Failure, Trajectory
from bench_critic.hand.observation import ObservationConfig, observe
from bench_critic.models.config import ModelsConfig
from bench_critic.models.fitting import failure_classifier
from bench_critic.plan_names import NO_SOLUTION, SOLVED
from bench_critic.planning.interfaces import make_cost
from bench_critic.planning.planner import Plan, Planner, PlanStats, TreePlannerConfig
from bench_critic.planning.problem import Problem, Workspace
from bench_critic.scenario import ScenarioError
from bench_critic.seeding import stream
from bench_critic.tracking.recording import recording_summary
from bench_critic.tracking.recording_feedback import particles_entity, replan_entity
from bench_critic.tracking.schemas import PARTICLES, REPLAN_PATHS, REPLANS, ROLLOUTS
from bench_critic.tracking.tables import read_table

from conftest import run_in_pool, suite_quick

# ---------------------------------------------------------------------- a toy with a known answer
DRIFT = np.array([0.0, 0.15])  # mm per step the real system moves that its model does not know of


class Integrator:
    """The model: x_{t+1} = x_t + u_t."""

    def rollout(self, start_states, actions):
        s0 = np.asarray(start_states, float)[:, None, :]
        return np.concatenate([s0, s0 + np.cumsum(np.asarray(actions), axis=1)], axis=1)


class DriftingIntegrator:
    """The real system: x_{t+1} = x_t + u_t + DRIFT, stepping on from where it is (as the hand's ``rollout``)."""

    def __init__(self, start):
        self.state = np.asarray(start, float)

    def rollout(self, actions, poses=False):
        a = np.asarray(actions, float)
        states = self.state + np.concatenate([np.zeros((1, 2)), np.cumsum(a + DRIFT, axis=0)])
        self.state = states[-1]
        return Trajectory(states, a.copy(), Failure.NONE)


TOY = Problem(start=np.array([-15.0, 0.0]), goal_center=np.array([15.0, 0.0]), goal_radius=1.0, obstacles=[],
              workspace=Workspace.box((-30, -20), (30, 20)), clearance_mm=0.5, success_radius=1.5)


def toy_planner(problem: Problem) -> Planner:
    return Planner(problem, Integrator(), make_cost("path_length"), TreePlannerConfig(iterations=800))


def toy_replanner(problem, seed, iterations, warm=None):
    return toy_planner(problem).solve(seed, iterations, warm=warm)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_on_a_drifting_system_the_open_loop_plan_misses_and_replanning_reaches_the_goal(seed):
    plan = toy_planner(TOY).solve(seed)
    assert plan.solved and TOY.in_goal(plan.states[-1])
    # Open loop: the drift the model lacks carries the object DRIFT x T off the planned end, out of the goal.
    ran = DriftingIntegrator(TOY.start).rollout(plan.actions)
    np.testing.assert_allclose(ran.states[-1], plan.states[-1] + len(plan.actions) * DRIFT)
    assert outcome_of(ran.states, ran.failure, TOY) == "missed_goal"
    # Replanning every 5 steps from where the system is: each segment drifts by 0.75 mm at most, and the last one ends
    # in the goal.
    config = ReplanConfig(k=5, iterations=400)
    r = replanning_rollout(DriftingIntegrator(TOY.start), plan, TOY, config, toy_replanner,
                           lambda j: stream(seed, "toy", j))
    assert r.outcome == "success" and r.final_distance_mm <= TOY.success_radius
    assert len(r.replans) >= 2 and all(p.status == SOLVED for p in r.replans)
    assert [p.index for p in r.replans] == list(range(1, len(r.replans) + 1))
    # Each replan starts where the system was after the steps before it, and the steps add up.
    steps = [0, *(p.step for p in r.replans)]
    assert all(b - a <= config.k for a, b in zip(steps, steps[1:], strict=False))
    for p in r.replans:
        np.testing.assert_array_equal(p.start, r.states[p.step])
    assert steps[-1] + r.replans[-1].executed_steps == len(r.states) - 1
    # It tracked each plan's prediction over the steps that plan ran: the drift of k steps at most, far below the
    # open-loop miss.
    assert r.planned.shape == r.states.shape and r.rmse_mm < 0.5 * len(plan.actions) * DRIFT[1]
    # No replan left: the plan plays to its end, exactly the open-loop rollout.
    once = replanning_rollout(DriftingIntegrator(TOY.start), plan, TOY, config.model_copy(update={"max_replans": 0}),
                              toy_replanner, lambda j: stream(seed, "toy", j))
    np.testing.assert_array_equal(once.states, ran.states)
    assert once.outcome == "missed_goal" and once.replans == ()


def test_a_replan_that_finds_no_plan_ends_the_rollout():
    plan = toy_planner(TOY).solve(0)

    def nothing(problem, seed, iterations, warm=None):
        return Plan(NO_SOLUTION, problem.start[None], np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=int),
                    np.zeros(0), float("nan"), float("nan"), PlanStats())

    r = replanning_rollout(DriftingIntegrator(TOY.start), plan, TOY, ReplanConfig(k=5), nothing,
                           lambda j: stream(0, "toy", j))
    assert len(r.states) == 6 and r.outcome == "missed_goal"
    assert [(p.index, p.step, p.status, p.planned_steps, p.executed_steps) for p in r.replans] == [
        (1, 5, NO_SOLUTION, 0, 0)]


class HistoryCost:
    """Path steps as cost; remembers the histories its edges were asked with."""

    name, n_history, monotone, needs_critic, queries_per_edge = "history", 3, True, False, 0

    def __init__(self):
        self.seen = []

    def edge(self, states, actions, durations, histories, trajectories):
        self.seen.append(np.array(histories))
        return np.asarray(durations, float)

    def accumulate(self, parent_cost, edge_cost, parent, edge):
        return np.asarray(parent_cost) + np.asarray(edge_cost)

    def heuristic(self, goal_distance):
        return np.zeros_like(np.asarray(goal_distance, float))

    def inflation(self, states, actions, durations, histories):
        return None


def test_a_replan_problem_starts_anywhere_after_the_actions_executed_before():
    from bench_critic.planning.geometry import Circle
    from bench_critic.workspace import ProblemError

    wall = Circle((0.0, 5.0), 3.0)
    near = np.array([0.0, 1.5])  # 0.5 mm from the wall: inside its 1 mm clearance
    with pytest.raises(ProblemError, match="not a valid position"):
        replace(TOY, start=near, obstacles=[wall], clearance_mm=1.0)
    posed = replace(TOY, obstacles=[wall], clearance_mm=1.0).from_state(near, [[0.1, 0.2], [0.3, 0.4]])
    assert not posed.strict_start and np.array_equal(posed.start, near)
    np.testing.assert_array_equal(posed.history(3), [[0.0, 0.0], [0.1, 0.2], [0.3, 0.4]])
    np.testing.assert_array_equal(posed.history(1), [[0.3, 0.4]])
    np.testing.assert_array_equal(TOY.history(2), np.zeros((2, 2)))  # at the grasp: no past action
    # The planner's first edges from the root see those actions as their history.
    cost = HistoryCost()
    Planner(posed, Integrator(), cost, TreePlannerConfig(iterations=1)).solve(0)
    np.testing.assert_array_equal(cost.seen[0][0], posed.history(3))


# ---------------------------------------------------------------------- on the hand
@pytest.fixture(scope="module")
def hand_setup(quick_data, quick_model, tmp_path_factory):
    """A short open problem on the hand (5 mm towards the palm, reached only within the planner's goal radius, so that
    a rollout takes several segments), the failure classifier and a plan."""
    from bench_critic.experiments.planning import start_and_loads

    ds, key, model_eps, _ = quick_data
    clf = failure_classifier(ds, key, model_eps, ModelsConfig(), 0, tmp_path_factory.mktemp("classifier"))
    start, loads = start_and_loads(ds)
    ws = Workspace.from_positions(ds.table[["x_mm", "y_mm"]].to_numpy(), 2.0, 3)
    problem = Problem(start=start, goal_center=start[:2] + [0.0, 5.0], goal_radius=1.5, obstacles=[], workspace=ws,
                      success_radius=1.5, load_range=loads)
    cost = make_cost("path_length")

    def replanner(p, seed, iterations, warm=None):
        return Planner(p, quick_model, cost, TreePlannerConfig(iterations=600), clf).solve(seed, iterations, warm=warm)

    plan = replanner(problem, 0, None)
    assert plan.solved and len(plan.actions) > 20, plan.stats.summary()
    return problem, plan, replanner


def test_the_default_execution_is_open_loop_and_gives_the_very_same_rollouts(quick_scenario, hand_setup):
    problem, plan, replanner = hand_setup
    sc = quick_scenario
    assert sc.planning.execution == OpenLoopConfig() and EXECUTIONS.names() == ("open_loop", "replan")
    trial = Trial(sc.hand, sc.seed, plan, problem, 3, (0, 1), 1, replanner)
    got = EXECUTIONS.get(sc.planning.execution.name)(sc.planning.execution, trial)
    want = roll_out(sc.hand, sc.seed, plan.actions, plan.states, problem, 3, (0, 1), poses=1)
    assert len(got) == len(want) == 3
    for a, b in zip(got, want, strict=True):
        assert (a.index, a.outcome, a.rmse_mm, a.final_distance_mm, a.replans) == (b.index, b.outcome, b.rmse_mm,
                                                                                    b.final_distance_mm, ())
        for name in ("positions", "states", "poses", "geometry"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _suffix_replanner(plan: Plan):
    """A 'replanner' that hands back the rest of ``plan`` (as many of its steps as were executed are cut off)."""

    def rest(problem, seed, iterations, warm=None):
        t = len(problem.start_history)
        if t >= len(plan.actions):
            return Plan(NO_SOLUTION, problem.start[None], np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=int),
                        np.zeros(0), float("nan"), float("nan"), PlanStats())
        return Plan(SOLVED, plan.states[t:], plan.actions[t:], plan.actions[t:], np.ones(len(plan.actions) - t, int),
                    np.zeros(len(plan.actions) - t), 0.0, 0.0, PlanStats())

    return rest


def test_a_replanning_rollout_continues_the_hand_without_resetting_it(quick_scenario, hand_setup):
    """Fed the rest of the same plan at every replan, a replanning rollout is the open-loop rollout step for step:
    each segment goes on from where the hand was, and the hand is reset once per rollout, not per segment."""
    problem, plan, _ = hand_setup
    sc = quick_scenario
    trial = Trial(sc.hand, sc.seed, plan, problem, 2, (0, 1), 1, _suffix_replanner(plan))
    segmented = replan(ReplanConfig(k=7), trial)
    whole = roll_out(sc.hand, sc.seed, plan.actions, plan.states, problem, 2, (0, 1), poses=1)
    for a, b in zip(segmented, whole, strict=True):
        n = len(a.states)
        assert len(a.replans) >= 2 or a.outcome == "success"
        assert [p.step for p in a.replans] == [min(7 * j, len(plan.actions)) for j in range(1, len(a.replans) + 1)]
        np.testing.assert_array_equal(a.states, b.states[:n])  # a replan that reached the goal may stop sooner
        assert n == len(b.states) or a.outcome == "success"
        if a.index == 0:  # the first rollout records the hand's pose, as open loop's does
            np.testing.assert_array_equal(a.poses, b.poses[:n])
            np.testing.assert_array_equal(a.geometry, b.geometry)
        assert (a.poses is None) == (b.poses is None)
        np.testing.assert_array_equal(a.planned, plan.states[:n])  # each plan's steps, concatenated


def test_a_replanning_rollout_on_the_hand_records_its_replans_stops_at_the_limits_and_repeats(quick_scenario,
                                                                                               hand_setup):
    problem, plan, replanner = hand_setup
    sc = quick_scenario
    trial = Trial(sc.hand, sc.seed, plan, problem, 2, (0, 1), 0, replanner)
    config = ReplanConfig(k=10, iterations=300, max_replans=2)
    rollouts = replan(config, trial)
    for r in rollouts:
        assert 1 <= len(r.replans) <= 2 and r.poses is None
        for p in r.replans:
            # planned from the state the hand was in after the steps before it (where the previous segment ended)
            np.testing.assert_array_equal(p.start, r.states[p.step])
            assert p.iterations == 300 and p.plan_time_s > 0 and p.status in (SOLVED, NO_SOLUTION)
        # k steps of each plan before the next replan (all of a plan shorter than that)
        steps = [0, *(p.step for p in r.replans)]
        plan_steps = [len(plan.actions), *(p.planned_steps for p in r.replans)]
        assert [b - a for a, b in zip(steps, steps[1:], strict=False)] == [min(config.k, n) for n in plan_steps[:-1]]
        if r.replans[-1].status == SOLVED:  # the last plan played to its end (or to the goal)
            assert len(r.states) - 1 == r.replans[-1].step + r.replans[-1].executed_steps
        assert np.isfinite(r.rmse_mm) and r.planned.shape[1] == r.states.shape[1]
    # The same seeds: the same rollouts, the same replans (but for their planning time).
    again = replan(config, trial)
    for a, b in zip(rollouts, again, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        assert (a.outcome, a.rmse_mm) == (b.outcome, b.rmse_mm)
        assert [replace(p, plan_time_s=0, start=None) for p in a.replans] == [
            replace(p, plan_time_s=0, start=None) for p in b.replans]
    # The step limit: no more than max_steps, the last segment cut short.
    short = replan(ReplanConfig(k=10, iterations=300, max_steps=15), replace(trial, count=1))[0]
    assert len(short.states) - 1 <= 15 and [p.step for p in short.replans] == [10][:len(short.replans)]


def test_with_the_observation_model_on_a_replan_plans_from_the_observed_state(quick_scenario, hand_setup):
    problem, plan, replanner = hand_setup
    sc = quick_scenario
    hand = sc.hand.model_copy(update={"observation": ObservationConfig(quantisation_mm=0.5)})
    trial = Trial(hand, sc.seed, plan, problem, 1, (0, 1), 0, replanner)
    r = replan(ReplanConfig(k=10, iterations=300, max_replans=2), trial)[0]
    on_grid = np.allclose(r.positions / 0.5, np.round(r.positions / 0.5))
    assert on_grid and r.replans and all(np.allclose(p.start[:2] / 0.5, np.round(p.start[:2] / 0.5)) for p in r.replans)
    # No replan left: the observed open-loop rollout, as roll_out observes it.
    once = replan(ReplanConfig(max_replans=0), trial)[0]
    want = roll_out(hand, sc.seed, plan.actions, plan.states, problem, 1, (0, 1))[0]
    np.testing.assert_array_equal(once.states, want.states)


def test_an_observation_that_continues_keeps_its_first_reading():
    s = np.column_stack([np.linspace(0, 3, 6), np.zeros(6), np.full(6, 2.0), np.full(6, 2.0)])
    before = np.array([9.0, 9.0, 1.0, 1.0])
    config = ObservationConfig(noise_mm=0.3, load_dropout_probability=0.5)
    out = observe(s, config, np.random.default_rng(0), continues=before)
    fresh = observe(s, config, np.random.default_rng(0))
    np.testing.assert_array_equal(out[0], before)
    np.testing.assert_array_equal(out[1:], fresh[1:])  # the same draws for the other rows
    stuck = observe(s, ObservationConfig(repeat_probability=1.0), np.random.default_rng(0), continues=before)
    assert (stuck[:, :2] == before[:2]).all()  # a repeated frame repeats the reading it continues


# ---------------------------------------------------------------------- planning runs
GOAL = {"center": [0.0, -93.0], "radius": 1.5, "success_radius": 1.5, "obstacles": []}  # ~5 mm towards the palm


def small_run(**planning):
    return suite_quick({"planning": {"variants": ["STANDARD"], "seeds": 1, "rollouts": 2, "goals": [GOAL],
                                     "planner": {"iterations": 600}, **planning}})


def test_the_default_execution_leaves_a_planning_run_as_it_was(quick_cache, quick_data, tmp_path):
    sc = small_run()
    # The default is left out of the resolved form: every scenario's hash stays what it was.
    assert "execution" not in sc.model_dump(mode="json")["planning"]
    assert small_run(execution={"name": "open_loop"}).digest() == small_run(execution="open_loop").digest() == \
        sc.digest()
    out = run_in_pool(sc, tmp_path / "run", quick_cache, workers=1)
    assert {p.stem for p in out.glob("*.parquet")} == {"plans", "rollouts", "paths", "hand_poses", "tree", "summary",
                                                       "paired"}
    # Its rollouts are roll_out's of the stored plan.
    paths = read_table(out / "paths")
    planned = paths[paths["kind"] == "plan"]
    states = planned[["x_mm", "y_mm", "load_left_n", "load_right_n"]].to_numpy()
    actions = planned[["u_left", "u_right"]].to_numpy()[:-1]
    problem = planning_setup(sc, quick_cache).problems[0]
    want = roll_out(sc.hand, sc.seed, actions, states, problem, 2, (0, 0), poses=1)
    rows = read_table(out / "rollouts", ROLLOUTS)
    assert list(rows["outcome"]) == [r.outcome for r in want]
    assert list(rows["rmse_mm"]) == [r.rmse_mm for r in want]
    assert list(rows["steps_executed"]) == [len(r.positions) - 1 for r in want]
    rolled = paths[paths["kind"] == "rollout"]
    np.testing.assert_array_equal(rolled[["x_mm", "y_mm"]].to_numpy(), np.concatenate([r.positions for r in want]))


def test_a_replanning_run_stores_one_row_per_replan(quick_cache, quick_data, tmp_path):
    sc = small_run(execution={"name": "replan", "k": 10, "iterations": 300, "max_replans": 2})
    out = run_in_pool(sc, tmp_path / "run", quick_cache, workers=1)
    replans, rollouts = read_table(out / "replans", REPLANS), read_table(out / "rollouts", ROLLOUTS)
    assert len(rollouts) == 2 and len(replans) >= 1
    assert set(replans["plan_id"]) == {"STANDARD/g0/s0"} and replans["rollout"].isin([0, 1]).all()
    for k, group in replans.groupby("rollout"):
        assert list(group["replan"]) == list(range(1, len(group) + 1)) and list(group["step"]) == [
            10 * j for j in range(1, len(group) + 1)]
        ran = int(rollouts.loc[rollouts["rollout"] == k, "steps_executed"].iloc[0])
        assert group["step"].max() <= ran
    assert (out / "replans.csv").is_file() and (out / "report.md").is_file()
    report = (out / "report.md").read_text()  # the report says how the plans were executed, not "open loop"
    found = int((replans["status"] == "solved").sum())
    assert ("executed with `replan` (iterations 300, k 10, max_replans 2, max_steps 1000, warm_start True) (" in report)
    assert f" ({len(replans)} replans, {found} of them found a plan;" in report
    assert "rolled out open loop" not in report and "- Rollouts in the physics engine only" in report
    # The detail rollout (rollout 0 of plan seed 0) keeps each solved replan's plan for the recording.
    paths = read_table(out / "replan_paths", REPLAN_PATHS)
    solved = replans[(replans["rollout"] == 0) & (replans["status"] == "solved")]
    assert sorted(set(paths["replan"])) == sorted(solved["replan"]) and set(paths["rollout"]) <= {0}
    for r in solved.itertuples():
        assert (paths["replan"] == r.replan).sum() == r.planned_steps + 1
    assert replan_entity(0, "STANDARD", 0, 0) in recording_summary(out / "recording.rrd")["entity_paths"] or \
        solved.empty


def test_variants_execute_and_plan_their_own_way_in_one_run(quick_cache, quick_data, tmp_path):
    """A variant's own execution (replanning beside open loop) and planner (over particles) in one run: the
    replanning arm's first plan is the open-loop arm's, so the two are paired on the very same plans."""
    replanning = {"name": "STANDARD-R", "cost": {"name": "path_length"},
                  "execution": {"name": "replan", "k": 15, "iterations": 200, "max_replans": 2}}
    particles = {"name": "PARTICLE", "cost": {"name": "path_length"}, "planner": {"particles": {"count": 20}}}
    sc = small_run(variants=["STANDARD", replanning, particles])
    assert sc.planning.replans and sc.planning.execution_for("STANDARD") == OpenLoopConfig()
    assert sc.planning.execution_for("STANDARD-R") == ReplanConfig(k=15, iterations=200, max_replans=2)
    out = run_in_pool(sc, tmp_path / "run", quick_cache, workers=1)
    plans = read_table(out / "plans").set_index("variant")
    paths = read_table(out / "paths")
    planned = {v: paths[(paths["variant"] == v) & (paths["kind"] == "plan")][["x_mm", "y_mm"]].to_numpy()
               for v in ("STANDARD", "STANDARD-R")}
    np.testing.assert_array_equal(planned["STANDARD"], planned["STANDARD-R"])
    replans = read_table(out / "replans", REPLANS)
    assert set(replans["variant"]) <= {"STANDARD-R"} and len(replans) >= 1
    particle_rows = read_table(out / "particles", PARTICLES)
    if plans.loc["PARTICLE", "status"] == SOLVED:
        last = particle_rows[particle_rows["segment"] == particle_rows["segment"].max()]
        assert len(last) == 20 and last["alive"].mean() >= 0.94
        assert particles_entity(0, "PARTICLE", 0) in recording_summary(out / "recording.rrd")["entity_paths"]
    report = (out / "report.md").read_text()
    by = report.split("and by variant: ", 1)[1].split(") (", 1)[0]
    assert by.startswith("STANDARD-R with `replan` (") and {"k 15", "iterations 200", "max_replans 2"} <= set(
        by.split(" (", 1)[1].split(", "))
    with pytest.raises(ScenarioError, match="STANDARD-R.*execution.k"):
        small_run(variants=["STANDARD", {**replanning, "execution": {"name": "replan", "k": 0}}])


# ---------------------------------------------------------------------- settings
@pytest.mark.parametrize("execution, message", [
    ({"name": "replan", "k": 0}, "planning.execution.k: Input should be greater than 0"),
    ({"name": "replan", "max_replans": -1}, "planning.execution.max_replans: Input should be greater than or equal"),
    ({"name": "replan", "iterations": "many"}, "planning.execution.iterations: Input should be a valid integer"),
    ({"name": "replan", "kk": 4}, "planning.execution.kk: unknown field"),
    ({"name": "replann"}, "planning.execution: unknown execution mode 'replann'; expected one of open_loop, replan"),
])
def test_bad_execution_settings_name_the_field(execution, message):
    with pytest.raises(ScenarioError, match="horseshoe.yaml") as err:
        suite_quick({"planning": {"execution": execution}})
    assert message in str(err.value)


def test_the_replan_settings_are_kept_in_the_resolved_scenario():
    sc = suite_quick({"planning": {"execution": {"name": "replan", "k": 40}}})
    assert sc.planning.execution == ReplanConfig(k=40) and sc.planning.execution.replans
    assert sc.model_dump(mode="json")["planning"]["execution"] == {"name": "replan", "k": 40, "iterations": None,
                                                                  "max_replans": 50, "max_steps": 1000,
                                                                  "warm_start": True}
    assert sc.digest() != suite_quick().digest()


def test_the_rest_of_a_plan_after_some_steps_cuts_the_segment_under_way():
    plan = Plan(SOLVED, np.zeros((8, 2)), np.zeros((7, 2)), np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]),
                np.array([3, 3, 1]), np.zeros(3), 0.0, 0.0, PlanStats())
    for done, want in ((0, [3, 3, 1]), (2, [1, 3, 1]), (3, [3, 1]), (6, [1]), (7, [])):
        actions, durations = remaining_segments(plan, done)
        assert durations.tolist() == want and len(actions) == len(want)
        np.testing.assert_array_equal(actions, plan.segment_actions[3 - len(want):])


def test_a_warm_started_replan_keeps_the_rest_of_the_plan_it_replaces():
    """Where the system did what the model said, the rest of the plan from where it is still reaches the goal: a
    warm-started replan of one node expansion has it (and is no longer), while one expansion from scratch cannot
    reach a goal more than one edge away (10 steps of at most 1.41 mm)."""
    plan = toy_planner(TOY).solve(0)
    done = 5
    posed = TOY.from_state(plan.states[done], plan.actions[:done])
    assert posed.goal_distance(posed.start[:2]) - TOY.goal_radius > 10 * np.sqrt(2)
    rest = remaining_segments(plan, done)
    rest_length = float(np.linalg.norm(np.diff(plan.states[done:], axis=0), axis=1).sum())
    for seed in range(3):
        warm = toy_planner(posed).solve(seed, 1, warm=rest)
        assert warm.solved and warm.path_length_mm <= rest_length + 1e-9
        np.testing.assert_array_equal(warm.states[0], plan.states[done])
        assert posed.in_goal(warm.states[-1]) and warm.stats.iterations == 1
        assert not toy_planner(posed).solve(seed, 1).solved
