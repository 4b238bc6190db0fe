"""Planning experiments (paper Fig. 4, Table I, Fig. 7): plan with every variant, roll each plan out.

Cells (goal, variant, plan seed): plan on the goal's problem with the variant's cost, then roll the
plan out ``rollouts`` times on the hand, as ``planning.execution`` says (evaluation/modes.py: open loop by
default; ``replan`` plans again on the way with the variant's planner, its replans in the ``replans`` table).
Every variant plans with the same model, classifier, problem and planner seed (``stream(seed, "plan", goal, s)``),
and its rollouts see the same variation seeds (``stream(seed, "rollout", goal, s, k)``): the comparison is paired.
A family of layouts (``planning.family``, planning/layouts.py) makes each layout's goals goals of their own (layout
by layout), so every layout's plans pair by seed the same way; ``problem.json`` records each goal's layout.

What every planner knows comes from the data: the start state is the mean grasp state of the collected
episodes, the workspace the positions they visited, the load range for sampling their 1st-99th
percentiles. The failure classifier is trained on all of H_model (also where the transition model gets
only a fraction of it, as in the Table I scenario).

Every plan is also scored by the yardstick critic (``planning.config.YARDSTICK``) along its segments (``critic``
in the paths table, ``hcritic_mean_mm`` in the plans table) when a variant uses that critic: one yardstick for
all.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench_critic.critics.algorithm1 import target_error, window_errors
from bench_critic.critics.context import make_critic
from bench_critic.critics.setup import CriticSetup, critic_context, prepare
from bench_critic.data.episodes import STATE_NAMES
from bench_critic.data.store import Dataset, data_key, split_episodes
from bench_critic.evaluation.execution import Trial
from bench_critic.evaluation.modes import EXECUTIONS
from bench_critic.executors import Executor, Sharing
from bench_critic.experiments.planning_extras import LARGE, RECORDED, extra_rows, extra_schemas
from bench_critic.hand.spec import GEOMETRY_NAMES, POSE_NAMES
from bench_critic.models.fitting import failure_classifier
from bench_critic.planning.config import YARDSTICK
from bench_critic.planning.costs import CriticEdges
from bench_critic.planning.interfaces import make_cost, make_planner
from bench_critic.planning.layouts import draw_layouts, pose_problem, random_goals
from bench_critic.planning.planner import Plan, Planner
from bench_critic.planning.problem import Problem, ProblemError, Workspace
from bench_critic.planning.reachability import require_reachable
from bench_critic.scenario import Scenario
from bench_critic.seeding import generator, stream
from bench_critic.tracking.atomic import atomic_write_text
from bench_critic.tracking.rundir import RunDir
from bench_critic.tracking.schemas import EDGES, HAND_POSES, PATHS, PLANS, ROLLOUTS, SCORES, TREE
from bench_critic.tracking.tables import read_table, write_table


# ---------------------------------------------------------------------- problems
def start_and_loads(dataset: Dataset) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The mean grasp state (the episodes' first states) and the loads' 1st-99th percentile range."""
    t = dataset.table
    start = t.loc[t["step"] == 0, list(STATE_NAMES)].to_numpy(float).mean(axis=0)
    loads = t[list(STATE_NAMES[2:])].to_numpy(float)
    return start, (np.percentile(loads, 1, axis=0), np.percentile(loads, 99, axis=0))


def build_problems(sc: Scenario, dataset: Dataset) -> list[Problem]:
    """The scenario's planning problems: its listed goals, then its random ones; with ``planning.family``, those of
    every layout in turn (planning/layouts.py), each layout's goals as goals of their own."""
    cfg = sc.planning
    xy = dataset.table[list(STATE_NAMES[:2])].to_numpy(float)
    workspace = Workspace.from_positions(xy, cfg.workspace.cell_mm, cfg.workspace.min_visits)
    start, load_range = start_and_loads(dataset)
    if cfg.family is not None:
        try:
            return [p for layout in draw_layouts(cfg, workspace, start, load_range, sc.seed) for p in layout.problems]
        except ProblemError as err:
            raise ProblemError(f"scenario {sc.name!r}: {err}") from None
    goals = list(cfg.goals)
    if cfg.random_goals:
        goals += random_goals(cfg.random_goals, cfg.clearance_mm, workspace, start, generator(sc.seed, "random-goals"))
    problems = []
    for g, spec in enumerate(goals):
        where = f"planning.goals[{g}]" if g < len(cfg.goals) else f"planning.random_goals (goal {g})"
        try:
            problems.append(pose_problem(cfg, spec, workspace, start, load_range, where))
        except ProblemError as err:
            raise ProblemError(f"scenario {sc.name!r}: {err}") from None
    return problems


# ---------------------------------------------------------------------- models: built by the driver, sent to workers
@dataclass
class PlanningSetup:
    critics: CriticSetup
    classifier: object
    problems: list[Problem]
    built: dict


_MEMO: dict[tuple[str, str], PlanningSetup] = {}


def planning_setup(sc: Scenario, cache_root: str | Path, executor=None, progress=None) -> PlanningSetup:
    """The data, models, critics' samples, classifier and problems of a planning scenario, once per process (the
    driver's: the cells get it from their map's context, :class:`CellsContext`)."""
    key = (sc.digest(), str(cache_root))
    if key not in _MEMO:
        cs = prepare(sc, cache_root, executor, progress)
        model_eps, _ = split_episodes(cs.dataset.episode_ids, sc.data.split.model_fraction, sc.seed)
        clf = failure_classifier(cs.dataset, data_key(sc), model_eps, sc.models, sc.seed, cache_root)
        _MEMO.clear()  # one scenario per process at a time
        _MEMO[key] = PlanningSetup(cs, clf, build_problems(sc, cs.dataset), {})
    return _MEMO[key]


def built_critic(setup: PlanningSetup, sc: Scenario, cache_root: str | Path, name: str):
    """The registered critic ``name`` on the setup's samples, built once per process."""
    if name not in setup.built:
        setup.built[name] = make_critic(name, critic_context(setup.critics, sc, cache_root))
    return setup.built[name]


_SENT: dict[str, PlanningSetup] = {}  # in a worker: the setup the driver sent, by scenario digest


@dataclass(frozen=True)
class CellsContext:
    """What every cell of a planning run shares (an ``executors.TaskContext``): the driver's setup with every critic
    its cells use already built, installed once per worker process -- so a cell reads no artifact cache."""

    digest: str
    setup: PlanningSetup

    def install(self) -> None:
        _SENT.clear()  # one scenario per process at a time
        _SENT[self.digest] = self.setup


def cells_context(sc: Scenario, cache_root: str | Path, setup: PlanningSetup,
                  score_with: tuple[str, ...] = ()) -> CellsContext:
    """The context of ``sc``'s cells: ``setup`` with the critics of its variants and ``score_with`` built here (on one
    torch thread, as a cell's worker builds; the ensemble a critic may ask for is trained or loaded here)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for name in dict.fromkeys([*(v.critic for v in sc.planning.variants if v.critic), *score_with]):
            built_critic(setup, sc, cache_root, name)
    finally:
        torch.set_num_threads(threads)
    return CellsContext(sc.digest(), setup)


def sent_setup(sc: Scenario) -> PlanningSetup:
    """The setup the driver sent this process for ``sc``'s cells (``CellsContext.install``)."""
    if sc.digest() not in _SENT:
        raise RuntimeError(f"scenario {sc.name!r}: no planning setup was sent to this process; map run_cell with "
                           "context=cells_context(...)")
    return _SENT[sc.digest()]


def segment_starts(plan: Plan) -> np.ndarray:
    """The step at which each of the plan's segments starts."""
    return np.concatenate([[0], np.cumsum(plan.segment_durations)[:-1]]).astype(int)


def segment_scores(plan: Plan, cost: CriticEdges, states: np.ndarray | None = None, which=slice(None)) -> np.ndarray:
    """The critic's edge value of the plan's segments (``which`` of them), with the actions before each as
    history, from the planned states at their starts (or ``states``: e.g. where a rollout actually was)."""
    if not plan.solved:
        return np.zeros(0)
    starts = segment_starts(plan)[which]
    histories = None
    if cost.n_history:
        padded = np.concatenate([np.zeros((cost.n_history, 2)), plan.actions])
        histories = np.stack([padded[t:t + cost.n_history] for t in starts]).reshape(len(starts), cost.n_history, 2)
    return cost.edge(plan.states[starts] if states is None else states, plan.segment_actions[which],
                     plan.segment_durations[which], histories, None)


def executed_segments(plan: Plan, states: np.ndarray, model, n_h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plan's segments a rollout (its ``states``) executed in full, and the model's actual (future, history)
    errors over each from the rollout's own state (Algorithm 1's conventions)."""
    starts, durations = segment_starts(plan), plan.segment_durations
    done = np.flatnonzero(starts + durations <= len(states) - 1)
    if not len(done):
        return done, np.zeros(0), np.zeros(0)
    future, history = window_errors(model, states, plan.actions[:len(states) - 1], starts[done], durations[done], n_h)
    return done, future, history


def executed_edges(plan: Plan, rollout, executed: tuple[np.ndarray, np.ndarray, np.ndarray], critics: dict, n_h: int,
                   ids: dict) -> list[dict]:
    """Each segment a rollout executed in full, as a tree edge the hand actually ran: the model's actual
    (future, history) errors over it from the rollout's own state (``executed``: :func:`executed_segments` of that
    rollout), and each critic's prediction for it from that state and from the planned state (what the planner
    asked)."""
    done, future, history = executed
    if not len(done):
        return []
    starts, durations = segment_starts(plan), plan.segment_durations
    rows = []
    for name, critic in critics.items():
        cost = CriticEdges(None, critic, n_h)
        real = segment_scores(plan, cost, rollout.states[starts[done]], done)
        planned = segment_scores(plan, cost, None, done)
        actual = target_error(critic.target, future, history)
        rows += [{**ids, "rollout": rollout.index, "segment": int(j), "steps": int(durations[j]), "critic": name,
                  "target": critic.target, "actual_mm": float(a), "predicted_real_mm": float(r),
                  "predicted_planned_mm": float(q), "error_future_mm": float(f), "error_history_mm": float(h)}
                 for j, a, r, q, f, h in zip(done, actual, real, planned, future, history, strict=True)]
    return rows


def step_actuals(plan: Plan, n_states: int, executed: tuple[np.ndarray, np.ndarray, np.ndarray],
                 target: str) -> np.ndarray:
    """Per state of a rollout (``n_states`` of them; ``executed``: its :func:`executed_segments`), the model's
    actual error over the plan's segment that step's action belongs to, as the critic ``target`` defines it; NaN
    where the segment was not run in full (and at the last state, which starts no action) -- the yardstick's
    ``critic`` column of the plan rows, measured."""
    out = np.full(n_states, np.nan)
    done, future, history = executed
    starts, durations = segment_starts(plan), plan.segment_durations
    for j, a in zip(done, target_error(target, future, history), strict=True):
        out[starts[j]:starts[j] + durations[j]] = a
    return out


def _loads(states: np.ndarray, t: int) -> tuple[float, float]:
    return (float(states[t, 2]), float(states[t, 3])) if states.shape[1] >= 4 else (float("nan"), float("nan"))


# ---------------------------------------------------------------------- cells
@dataclass(frozen=True)
class Cell:
    """One plan and its rollouts; the models come from the map's context (``CellsContext``), not from a cache."""

    scenario: Scenario
    goal: int
    variant: str
    seed: int
    score_with: tuple[str, ...] = ()  # critics that score the plan along its segments (the plan-ranking study)

    @property
    def plan_id(self) -> str:
        return f"{self.variant}/g{self.goal}/s{self.seed}"


def run_cell(cell: Cell) -> dict[str, list[dict]]:
    import torch

    torch.set_num_threads(1)
    started = time.perf_counter()
    sc, cfg = cell.scenario, cell.scenario.planning
    setup = sent_setup(sc)
    problem = setup.problems[cell.goal]
    n_h = sc.critics.n_history
    spec = next(v for v in cfg.variants if v.name == cell.variant)
    critic = None if spec.critic is None else setup.built[spec.critic]
    cost = make_cost(spec.cost, critic, n_h)
    planner_cfg = cfg.planner_for(spec.name)
    planner = make_planner(planner_cfg, problem, setup.critics.model, cost, setup.classifier)
    prepared = time.perf_counter()  # the data, models and critics (loaded or fitted once per worker process)
    plan = planner.solve(stream(sc.seed, "plan", cell.goal, cell.seed))
    planned = time.perf_counter()

    def replanner(posed: Problem, seed, iterations: int | None, warm=None) -> Plan:  # the variant's, from elsewhere
        again = make_planner(planner_cfg, posed, setup.critics.model, cost, setup.classifier)
        return again.solve(seed, iterations, warm=warm) if isinstance(again, Planner) else again.solve(seed, iterations)

    ids = {"plan_id": cell.plan_id, "variant": cell.variant, "goal": cell.goal, "plan_seed": cell.seed}
    yard = np.full(len(plan.actions), np.nan)
    yardstick = None
    if any(v.critic == YARDSTICK for v in cfg.variants) and plan.solved:
        yardstick = setup.built[YARDSTICK]
        scores = segment_scores(plan, CriticEdges(None, yardstick, n_h))
        yard = np.repeat(scores, plan.segment_durations)
    stats = plan.stats.summary()
    plan_row = {**ids, "status": plan.status, "cost": plan.cost, "path_length_mm": plan.path_length_mm,
                "planned_steps": len(plan.actions), "segments": len(plan.segment_durations),
                "hcritic_mean_mm": float(np.mean(yard)) if plan.solved else float("nan"),
                **{k: stats[k] for k in ("iterations", "nodes", "time_to_first_s", "iteration_to_first",
                                         "plan_time_s", "nodes_per_s", "model_calls", "critic_calls",
                                         "solutions", "pruned", "invalid_candidates")},
                # The iteration of the last improvement of the best cost: far below the budget = converged.
                "last_improvement_iteration": (plan.stats.best_cost_trace[-1][0] if plan.stats.best_cost_trace
                                               else -1),
                "best_cost_trace": json.dumps(plan.stats.best_cost_trace)}
    nan = float("nan")
    paths = [{**ids, "kind": "plan", "rollout": -1, "step": t, "x_mm": float(x), "y_mm": float(y),
              "critic": float(yard[t]) if t < len(yard) else nan, "outcome": "",
              **dict(zip(("load_left_n", "load_right_n"), _loads(plan.states, t), strict=True)),
              "u_left": float(plan.actions[t, 0]) if t < len(plan.actions) else nan,
              "u_right": float(plan.actions[t, 1]) if t < len(plan.actions) else nan, "actual_mm": nan}
             for t, (x, y) in enumerate(plan.states[:, :2])] if plan.solved else []
    rollouts, edges, poses, ran = [], [], [], []
    detail = cell.seed < cfg.detail_plans
    scoring = {name: setup.built[name] for name in cell.score_with}
    if plan.solved:
        trial = Trial(sc.hand, sc.seed, plan, problem, cfg.rollouts, (cell.goal, cell.seed),
                      cfg.detail_rollouts if detail else 0, replanner)
        execution = cfg.execution_for(spec.name)
        ran = EXECUTIONS.get(execution.name)(execution, trial)
        for r in ran:
            # The model's errors over the plan's segments the rollout ran: once, for the edges table and the paths
            # (not measured for a rollout that replanned: its later steps follow other plans).
            executed = (executed_segments(plan, r.states, setup.critics.model, n_h)
                        if (scoring or yardstick is not None) and not r.replans else None)
            if scoring and executed is not None:
                edges += executed_edges(plan, r, executed, scoring, n_h, ids)
            rollouts.append({**ids, "rollout": r.index, "success": r.success, "outcome": r.outcome,
                             "rmse_mm": r.rmse_mm, "final_distance_mm": r.final_distance_mm,
                             "steps_executed": len(r.positions) - 1})
            actual = (step_actuals(plan, len(r.states), executed, yardstick.target) if executed is not None
                      and yardstick is not None else np.full(len(r.states), nan))
            paths += [{**ids, "kind": "rollout", "rollout": r.index, "step": t, "x_mm": float(x), "y_mm": float(y),
                       "critic": nan, "outcome": r.outcome,
                       **dict(zip(("load_left_n", "load_right_n"), _loads(r.states, t), strict=True)),
                       "u_left": nan, "u_right": nan, "actual_mm": float(actual[t])}
                      for t, (x, y) in enumerate(r.positions)]
            if r.poses is not None:
                poses += [{**ids, "rollout": r.index, "step": t, **dict(zip(POSE_NAMES, map(float, pose), strict=True)),
                           **dict(zip(GEOMETRY_NAMES, map(float, r.geometry), strict=True))}
                          for t, pose in enumerate(r.poses)]
    executed_at = time.perf_counter()
    tree = []
    if detail and plan.tree is not None:
        nodes = plan.tree
        tree = [{**ids, "node": i, "parent": int(parent), "x_mm": float(x), "y_mm": float(y), "cost": float(c)}
                for i, (parent, (x, y), c) in enumerate(zip(nodes.parent, nodes.xy, nodes.cost, strict=True))]
    scores = []
    for name, critic in scoring.items() if plan.solved else ():
        values = segment_scores(plan, CriticEdges(None, critic, n_h))
        scores.append({**ids, "critic": name, "sum_mm": float(values.sum()), "mean_mm": float(values.mean()),
                       "weighted_mm": float(np.average(values, weights=plan.segment_durations))})
    # Where the cell's time went (wall clock, this worker): what reports add up per stage of a study.
    plan_row.update(setup_s=prepared - started, planning_s=planned - prepared, execution_s=executed_at - planned,
                    cell_s=time.perf_counter() - started)
    out = {"plans": [plan_row], "rollouts": rollouts, "paths": paths, "scores": scores, "edges": edges,
           "hand_poses": poses, "tree": tree}
    return {**out, **extra_rows(sc, ids, plan, ran)}


def cells(sc: Scenario, n_goals: int, score_with: tuple[str, ...] = ()) -> list[Cell]:
    """Every (goal, variant, plan seed) cell (a cell's models come with its map's context, not from a cache)."""
    cfg = sc.planning
    return [Cell(sc, g, v.name, s, score_with) for g in range(n_goals) for s in range(cfg.seeds)
            for v in cfg.variants]


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> dict:
    tables = plan_and_record(sc, run_dir, cache_root, executor, progress)
    with run_dir.stage("report"):
        report(run_dir.path)
    return tables


def plan_and_record(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None,
                    score_with: tuple[str, ...] = ()) -> dict:
    """Plan every cell, roll each plan out, and store the tables (``scores`` too with ``score_with``; ``replans``
    when the execution mode replans) and the recording: every stage of a planning run but its report."""
    with run_dir.stage("prepare"):
        setup = planning_setup(sc, cache_root, executor, progress)
        problems = setup.problems
    run_dir.record(cache_keys={**setup.critics.keys, "classifier": setup.classifier.info.get("key")},
                   start_state=problems[0].start.tolist())
    specs = [p.spec(g) for g, p in enumerate(problems)]  # what reports and the recording draw
    atomic_write_text(run_dir.path / "problem.json", json.dumps({"problems": specs}, indent=1))
    todo = cells(sc, len(problems), score_with)
    extra = extra_schemas(sc)
    out: dict[str, list[dict]] = {"plans": [], "rollouts": [], "paths": [], "scores": [], "edges": [],
                                  "hand_poses": [], "tree": [], **{s.name: [] for s in extra}}
    with run_dir.stage("plan_and_roll_out"):
        def context() -> CellsContext:  # what the cells plan with travels with their map, not through the cache
            built = time.perf_counter()
            out = cells_context(sc, cache_root, setup, score_with)
            run_dir.record(cells_context_s=round(time.perf_counter() - built, 2))  # the critics' fits, done here
            return out

        sharing = Sharing(executor, context)
        for res in run_dir.map_cells("plan_and_roll_out", run_cell, todo, [c.plan_id for c in todo], sharing,
                                     progress):
            for k in out:
                out[k] += res.get(k, [])  # cells stored before the recording's detail existed carry none
    tables = {s.name: s.frame(out[s.name])
              for s in (PLANS, ROLLOUTS, PATHS, HAND_POSES, TREE, *((SCORES, EDGES) if score_with else ()), *extra)}
    for name, table in tables.items():  # the per-edge, per-node and per-particle tables are large: parquet only
        write_table(table, run_dir.path / name, csv=name not in (EDGES.name, TREE.name, HAND_POSES.name, *LARGE))
    with run_dir.stage("recording"):
        size = record(run_dir.path)
    run_dir.record(recording_bytes=size)  # whether results/ may commit it (COMMIT_LIMIT_BYTES)
    return tables


def record(run_dir: str | Path) -> int:
    """(Re)write the run's Rerun recording from its stored problems and tables; returns its size in bytes."""
    from bench_critic.tracking.recording import write_recording
    from bench_critic.tracking.rundir import read_manifest

    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    if manifest.get("paths_layouts") is not None:
        raise ValueError(f"{run_dir}/manifest.json: paths_layouts: this copy keeps the paths of the first "
                         f"{manifest['paths_layouts']} layouts only (bench-critic report --out); rewrite the recording "
                         "in the run directory that made it")
    specs = json.loads((run_dir / "problem.json").read_text())["problems"]
    optional = {schema.name: read_table(run_dir / schema.name, schema) if (run_dir / f"{schema.name}.parquet").exists()
                else None for schema in RECORDED}  # where the run has them (older runs lack some)
    written = write_recording(run_dir / "recording.rrd", specs, read_table(run_dir / "plans", PLANS),
                              read_table(run_dir / "paths", PATHS), **optional,
                              recording_id=f"{manifest['scenario']}-{manifest['hash']}")
    return written.stat().st_size


def report(run_dir: str | Path) -> str:
    from bench_critic.reports.planning import write_planning_report

    return write_planning_report(run_dir)


def trim(run_dir: str | Path) -> None:
    from bench_critic.reports.planning import keep_figure_paths

    keep_figure_paths(run_dir)


def check(sc: Scenario, dataset: Dataset) -> None:
    """The scenario's planning problems can be posed on the workspace its data visited, and each goal is connected
    to the start through it (planning/reachability.py; raises ProblemError)."""
    ws = sc.planning.workspace
    for problem in build_problems(sc, dataset):
        try:
            require_reachable(problem)
        except ProblemError as err:
            raise ProblemError(f"scenario {sc.name!r}: {err}; the workspace estimate (planning.workspace: "
                               f"{ws.cell_mm:g} mm cells visited at least {ws.min_visits} times) needs more data "
                               "around the goal (data.episodes) or other settings") from None
