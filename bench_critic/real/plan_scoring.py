"""Critics on the authors' real plan rollouts: score each ISRR plan before it runs, rank the plans by what it did.

The authors' ISRR plans (``avishais/t42_autonomous_system``, ``hand_control/plans/ISRR_submission``) hold, per plan,
its actions at the 10 Hz tick (``*_plan.txt``), their model's predicted trajectory (``*_traj.txt``: x, y, load 1,
load 2 per tick) and ten real open-loop rollouts (``*_plan.pkl``). Here a plan is mapped to our control step as
the recordings' import maps an episode (``bench_critic/real/t42.py``: 4 ticks per step, a step's state the mean of
its ticks' predicted states, its action the one at its first tick, both scaled), cut into segments (runs of one
action, split into near-equal pieces no longer than the critics' trained ``n_range``), and scored by each critic
along its segments as our ranking study scores a plan (``experiments/planning.py: segment_scores``). Outcomes per
plan come from its real rollouts with ``real/instrument.py``'s decisions (frozen rollouts left out, start-aligned
error, its completeness rule); the ranking statistics are ``reports/ranking.py``'s ``ranking_table``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from bench_critic.real.instrument import Executions, execution_spread, path_length, read_isrr_plan, without_frozen
from bench_critic.real.t42 import ACTION_SCALE, LOAD_SCALE, ROWS_PER_STEP

GOAL_RADIUS_MM = 10.0  # the authors' "reached goal" radius (rollout_t42/src/run_plans.py, ``r``)
COMPLETE_SLACK = 2  # execution_spread's: a rollout at most 2 rows shorter than the trajectory is complete
MAX_FROZEN_SHARE = 0.5  # execution_spread's: longer frozen runs are a lost camera track
CRITIC_STATS = ("sum_mm", "mean_mm", "weighted_mm")
# Outcomes, each oriented so that larger is worse: a scorer that ranks plans well correlates positively.
OUTCOMES = {"rmse_authors_mm": "RMSE to the authors' prediction (mm, start-aligned)",
            "rmse_ours_mm": "RMSE to our model's prediction (mm, start-aligned)",
            "miss_rate": "share of rollouts not reaching the goal",
            "failure_rate": "share of rollouts that failed (ended early)"}
_NAME = re.compile(r"^(?P<variant>[a-z]+)_goal(?P<x>-?[0-9.]+)_(?P<y>-?[0-9.]+)_n(?P<n>[0-9]+)$")


@dataclass(frozen=True)
class IsrrPlan:
    """One ISRR plan: the authors' files, as read (positions mm, loads in raw servo units, actions per tick)."""

    name: str
    variant: str
    goal: np.ndarray  # (2,) mm, camera frame, from the file name
    tick_actions: np.ndarray  # (N, 2)
    tick_traj: np.ndarray  # (N + 1, 4) x, y, load 1, load 2 predicted per tick
    executions: Executions  # rollouts' and prediction's positions (real/instrument.py's reader)


def parse_name(name: str) -> tuple[str, np.ndarray]:
    """(variant, goal (2,)) of an ISRR plan's name such as ``naive_goal-25.0_65.0_n64873``."""
    m = _NAME.match(name)
    if m is None:
        raise ValueError(f"{name!r}: not an ISRR plan name (<variant>_goal<x>_<y>_n<number>)")
    return m["variant"], np.array([float(m["x"]), float(m["y"])])


def read_plans(folder: str | Path) -> tuple[list[IsrrPlan], list[str]]:
    """The rolled-out plans of an ISRR-format ``folder`` (sorted by name) and the entries skipped, with why: a
    plan without its ``_traj.txt`` or ``_plan.txt``, a ``_plan.txt`` without rollouts (``_plan.pkl``), and any
    sub-folder (the one there holds a plan rolled out with every third action only; real/instrument.py)."""
    folder = Path(folder)
    plans, skipped = [], []
    for pkl in sorted(folder.glob("*_plan.pkl")):
        name = pkl.name.removesuffix("_plan.pkl")
        traj, acts = folder / f"{name}_traj.txt", folder / f"{name}_plan.txt"
        if not traj.is_file() or not acts.is_file():
            skipped.append(f"{pkl.name} (no {'_traj.txt' if not traj.is_file() else '_plan.txt'})")
            continue
        variant, goal = parse_name(name)
        actions = np.loadtxt(acts, delimiter=",", ndmin=2)[:, :2]
        tick_traj = np.loadtxt(traj, delimiter=",", ndmin=2)
        if tick_traj.shape[1] < 4 or len(tick_traj) < len(actions):
            raise ValueError(f"{traj}: expected at least {len(actions)} rows of x, y, load 1, load 2, got "
                             f"shape {tick_traj.shape}")
        plans.append(IsrrPlan(name, variant, goal, actions, tick_traj[:, :4], read_isrr_plan(pkl, traj)))
    skipped += [f"{p.name} (no _plan.pkl: not rolled out)" for p in sorted(folder.glob("*_plan.txt"))
                if not (folder / f"{p.name.removesuffix('.txt')}.pkl").is_file()]
    skipped += [f"{p.name}/ (a sub-folder: another format)" for p in sorted(folder.iterdir()) if p.is_dir()]
    return plans, skipped


# --------------------------------------------------------------------------- the plan at our control step


def _blocks(values: np.ndarray, rows: int) -> np.ndarray:
    """Means of consecutive ``rows``-row blocks of ``values`` (the last block may be shorter)."""
    n = len(values)
    starts = np.arange(0, n, rows)
    return np.add.reduceat(values, starts, axis=0) / np.diff(np.r_[starts, n])[:, None]


def to_steps(tick_actions: np.ndarray, tick_traj: np.ndarray,
             rows: int = ROWS_PER_STEP) -> tuple[np.ndarray, np.ndarray]:
    """A plan at our control step, mapped as the import maps a recorded episode: ``rows`` ticks per step; a step's
    state the mean of its ticks' states (positions mm, loads x ``LOAD_SCALE``, load 2's sign flipped), its action
    the one at its first tick x ``ACTION_SCALE``. N ticks make ceil(N / rows) states and one action fewer.

    Returns (states (K + 1, 4), actions (K, 2))."""
    n = len(tick_actions)
    if n < rows + 1:
        raise ValueError(f"a plan of {n} ticks makes fewer than 2 control steps of {rows} ticks")
    traj = np.asarray(tick_traj, float)[:n]
    means = _blocks(traj[:, :4], rows)
    states = np.column_stack([means[:, :2], means[:, 2] * LOAD_SCALE, -means[:, 3] * LOAD_SCALE])
    actions = np.asarray(tick_actions, float)[np.arange(len(states) - 1) * rows] * ACTION_SCALE
    return states, actions


def segments(actions: np.ndarray, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(start step, steps) of each segment: each run of one action, split into ceil(L / ``max_steps``) pieces
    whose lengths differ by at most one (so none exceeds the critics' trained horizon)."""
    if max_steps < 1:
        raise ValueError(f"max_steps must be at least 1, got {max_steps}")
    a = np.asarray(actions, float)
    if len(a) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    change = np.r_[True, np.any(a[1:] != a[:-1], axis=1)]
    run_starts = np.flatnonzero(change)
    run_lengths = np.diff(np.r_[run_starts, len(a)])
    starts, lengths = [], []
    for s, length in zip(run_starts, run_lengths, strict=True):
        pieces = -(-int(length) // max_steps)
        sizes = np.full(pieces, length // pieces) + (np.arange(pieces) < length % pieces)
        starts += list(s + np.r_[0, np.cumsum(sizes)[:-1]])
        lengths += list(sizes)
    return np.asarray(starts, int), np.asarray(lengths, int)


def as_plan(states: np.ndarray, actions: np.ndarray, max_steps: int):
    """A solved ``Plan`` of these states and actions, its segments from :func:`segments` (what ``segment_scores``
    reads)."""
    from bench_critic.planning.planner import SOLVED, Plan, PlanStats

    starts, durations = segments(actions, max_steps)
    return Plan(SOLVED, np.asarray(states, float), np.asarray(actions, float), np.asarray(actions, float)[starts],
                durations, np.zeros(len(durations)), 0.0, float(path_length(states[:, :2])[-1]), PlanStats())


def critic_scores(plan, critics: dict, n_history: int) -> list[dict]:
    """Per critic, the plan's segment scores (``segment_scores``: the critic's predicted error of each segment from
    its start state, with the actions before it as history) summed, averaged, and averaged by segment steps."""
    from bench_critic.experiments.planning import segment_scores
    from bench_critic.planning.costs import CriticEdges

    rows = []
    for name, critic in critics.items():
        values = segment_scores(plan, CriticEdges(None, critic, n_history))
        rows.append({"critic": name, "segments": len(values), "sum_mm": float(values.sum()),
                     "mean_mm": float(values.mean()),
                     "weighted_mm": float(np.average(values, weights=plan.segment_durations))})
    return rows


# --------------------------------------------------------------------------- what the rollouts did


def rollout_outcomes(ex: Executions, goal: np.ndarray, radius_mm: float = GOAL_RADIUS_MM,
                     slack: int = COMPLETE_SLACK, max_frozen_share: float = MAX_FROZEN_SHARE) -> pd.DataFrame:
    """One row per kept rollout (frozen ones left out, as ``execution_spread`` does): ``complete`` (at most
    ``slack`` rows shorter than the predicted trajectory), ``reached`` (its last recorded position within
    ``radius_mm`` of the goal, as the authors count it, complete or not) and ``rmse_authors_mm`` (start-aligned
    RMSE to the predicted trajectory; their mean is ``execution_spread``'s ``rmse_to_plan_aligned_mm``)."""
    kept, _ = without_frozen(ex, max_frozen_share)
    n_rows = len(kept.planned)
    rows = []
    for k, r in enumerate(kept.rollouts):
        aligned = r - r[0] + kept.planned[0]
        m = min(len(aligned), n_rows)
        rows.append({"rollout": k, "rows": len(r), "complete": bool(len(r) >= n_rows - slack),
                     "reached": bool(np.linalg.norm(r[-1] - goal) <= radius_mm),
                     "rmse_authors_mm": float(np.sqrt(np.mean(np.sum((aligned[:m] - kept.planned[:m]) ** 2,
                                                                     axis=1))))})
    return pd.DataFrame(rows)


def rmse_to_prediction(predicted_xy: np.ndarray, rollouts: tuple[np.ndarray, ...],
                       rows: int = ROWS_PER_STEP) -> np.ndarray:
    """Per rollout (tick rows, positions), the start-aligned position RMSE to a prediction at our control step
    (``predicted_xy`` (K + 1, 2)): the rollout is block-averaged as the import does, over the steps both have."""
    out = []
    for r in rollouts:
        steps = _blocks(np.asarray(r, float)[:, :2], rows)
        steps = steps - steps[0] + predicted_xy[0]
        m = min(len(steps), len(predicted_xy))
        out.append(float(np.sqrt(np.mean(np.sum((steps[:m] - predicted_xy[:m]) ** 2, axis=1)))))
    return np.asarray(out)


def plan_table(plans: list[IsrrPlan], model, critics: dict, n_history: int, max_steps: int) -> tuple[pd.DataFrame,
                                                                                                      pd.DataFrame]:
    """(one row per plan: its facts, outcomes and every critic's scores (wide, ``<critic>:<stat>``); one row per
    kept rollout). ``model`` (ours) predicts each plan from its first state: the ``rmse_ours_mm`` outcome."""
    rows, rolls = [], []
    for p in plans:
        states, actions = to_steps(p.tick_actions, p.tick_traj)
        plan = as_plan(states, actions, max_steps)
        per = rollout_outcomes(p.executions, p.goal)
        kept, frozen = without_frozen(p.executions, MAX_FROZEN_SHARE)
        spread = execution_spread(p.executions, COMPLETE_SLACK, MAX_FROZEN_SHARE)
        ours = model.rollout(states[:1], actions[None])[0, :, :2]
        per["rmse_ours_mm"] = rmse_to_prediction(ours, kept.rollouts)
        row = {"plan": p.name, "variant": p.variant, "goal": f"{p.goal[0]:g},{p.goal[1]:g}",
               "goal_x_mm": float(p.goal[0]), "goal_y_mm": float(p.goal[1]),
               "ticks": len(p.tick_actions), "planned_steps": len(actions), "segments": len(plan.segment_durations),
               "path_length_mm": float(path_length(p.executions.planned)[-1]), "rollouts": len(per),
               "frozen": frozen, "complete": int(per["complete"].sum()), "reached": int(per["reached"].sum()),
               "start_offset_mm": spread["start_offset_mm"],
               "rmse_authors_mm": float(per["rmse_authors_mm"].mean()),
               "rmse_ours_mm": float(per["rmse_ours_mm"].mean())}
        if row["complete"] != spread["complete"] or not np.isclose(row["rmse_authors_mm"],
                                                                   spread["rmse_to_plan_aligned_mm"]):
            raise AssertionError(f"{p.name}: rollout outcomes disagree with execution_spread")  # same rules, one place
        row["miss_rate"] = 1 - row["reached"] / row["rollouts"]
        row["failure_rate"] = 1 - row["complete"] / row["rollouts"]
        for s in critic_scores(plan, critics, n_history):
            row.update({f"{s['critic']}:{stat}": s[stat] for stat in CRITIC_STATS})
        rows.append(row)
        rolls.append(per.assign(plan=p.name))
    return pd.DataFrame(rows), pd.concat(rolls, ignore_index=True)


# --------------------------------------------------------------------------- ranking


def ranking_rows(plans: pd.DataFrame, rollouts: pd.DataFrame, critics: list[str], resamples: int = 2000,
                 seed: int = 0) -> pd.DataFrame:
    """Per scorer (each critic's sum / mean / weighted mean, the planned steps, the path length) and outcome, the
    estimate and 95 % percentile interval (bootstrap over plans) from ``reports.ranking.ranking_table``, tidy:
    ``score, outcome, statistic (spearman | auc), plans, estimate, low, high``. Outcomes are oriented so that larger
    is worse (``OUTCOMES``); AUC is at the rollout level (a missed / failed rollout's plan scored higher than a
    reaching / complete one's, ties half). ``| steps`` scores have the planned steps partialled out."""
    from bench_critic.reports.ranking import ranking_table

    ids = plans["plan"].to_numpy()
    plans_in = pd.DataFrame({"plan_id": ids, "status": "solved", "path_length_mm": plans["path_length_mm"],
                             "planned_steps": plans["planned_steps"]})
    scores = pd.DataFrame([{"plan_id": r["plan"], "critic": c, **{s: r[f"{c}:{s}"] for s in CRITIC_STATS}}
                           for r in plans.to_dict("records") for c in critics])
    out = []
    for binary, rmse in (("reached", "rmse_authors_mm"), ("complete", "rmse_ours_mm")):
        rolls = pd.DataFrame({"plan_id": rollouts["plan"], "success": rollouts[binary], "rmse_mm": rollouts[rmse]})
        table = ranking_table(plans_in, rolls, scores, resamples=resamples, seed=seed)
        rate = "miss_rate" if binary == "reached" else "failure_rate"
        for r in table.to_dict("records"):
            base = {"score": r["score"], "plans": r["plans"]}
            out.append({**base, "outcome": rmse, "statistic": "spearman", "estimate": r["spearman_rmse"],
                        "low": r.get("spearman_rmse_low", np.nan), "high": r.get("spearman_rmse_high", np.nan)})
            # the success rate's Spearman, negated: with the miss / failure rate
            out.append({**base, "outcome": rate, "statistic": "spearman", "estimate": -r["spearman_success_rate"],
                        "low": -r.get("spearman_success_rate_high", np.nan),
                        "high": -r.get("spearman_success_rate_low", np.nan)})
            out.append({**base, "outcome": rate, "statistic": "auc", "estimate": r["auc_failure"],
                        "low": r.get("auc_failure_low", np.nan), "high": r.get("auc_failure_high", np.nan)})
    return pd.DataFrame(out)


def _stats(values: np.ndarray, outcome: np.ndarray, bad: np.ndarray | None, n: np.ndarray | None) -> tuple:
    """(Spearman of ``values`` with ``outcome``, rollout-level AUC against ``bad`` of ``n`` rollouts per plan)."""
    from bench_critic.models.classifier import roc_auc

    rho = float(spearmanr(values, outcome).statistic) if len(values) >= 3 else float("nan")
    if bad is None:
        return rho, float("nan")
    auc = roc_auc(np.r_[values, values], np.repeat([True, False], len(values)), np.r_[bad, n - bad])
    return rho, auc


def clustered_intervals(plans: pd.DataFrame, score: str, outcome: str, clusters: str = "goal",
                        resamples: int = 2000, seed: int = 0) -> dict:
    """Spearman (and, for a rate, AUC) of ``score`` with ``outcome`` with 95 % intervals from resampling whole
    ``clusters`` (plans towards one goal share its region and its rollouts' session): the honest interval when
    plans are not independent. ``plans`` needs ``rollouts`` and, for rates, ``reached`` / ``complete``."""
    v, y = plans[score].to_numpy(float), plans[outcome].to_numpy(float)
    n = plans["rollouts"].to_numpy(float)
    bad = {"miss_rate": n - plans["reached"].to_numpy(float) if "reached" in plans else None,
           "failure_rate": n - plans["complete"].to_numpy(float) if "complete" in plans else None}.get(outcome)
    ok = np.isfinite(v) & np.isfinite(y)
    labels, codes = np.unique(plans[clusters].to_numpy()[ok], return_inverse=True)
    v, y, n = v[ok], y[ok], n[ok]
    bad = None if bad is None else bad[ok]
    est = _stats(v, y, bad, n)
    rng = np.random.default_rng(seed)
    members = [np.flatnonzero(codes == c) for c in range(len(labels))]
    boot = []
    for _ in range(resamples):
        idx = np.concatenate([members[c] for c in rng.integers(0, len(labels), len(labels))])
        boot.append(_stats(v[idx], y[idx], None if bad is None else bad[idx], n[idx]))
    boot = np.array(boot, float).reshape(-1, 2)
    q = np.full((2, 2), np.nan)
    for j in range(2):  # the AUC is NaN throughout for a continuous outcome
        if np.isfinite(boot[:, j]).any():
            q[:, j] = np.nanquantile(boot[:, j], [0.025, 0.975])
    return {"clusters": len(labels), "spearman": est[0], "spearman_low": float(q[0, 0]),
            "spearman_high": float(q[1, 0]), "auc": est[1], "auc_low": float(q[0, 1]), "auc_high": float(q[1, 1])}


def detectable_spearman(n: int, alpha: float = 0.05, power: float = 0.8) -> dict:
    """What ``n`` plans can detect: the |Spearman| a two-sided test at ``alpha`` needs (t approximation), and the
    true correlation found with probability ``power`` (Fisher z with Spearman's variance 1.06 / (n - 3))."""
    from scipy.stats import norm, t

    tc = float(t.ppf(1 - alpha / 2, n - 2))
    critical = tc / np.sqrt(n - 2 + tc**2)
    z = (norm.ppf(1 - alpha / 2) + norm.ppf(power)) * np.sqrt(1.06 / (n - 3))
    return {"plans": n, "critical_abs_rho": float(critical), "rho_at_power": float(np.tanh(z)),
            "alpha": alpha, "power": power}
