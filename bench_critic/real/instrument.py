"""Sim-to-real figures: the instrument on any system's dataset, and the spread of repeated open-loop executions.

``scripts/sim_to_real.py`` puts the real Model-T42 recordings (``bench_critic/real/t42.py``) beside the simulated
hands, each at its own control step: step lengths, workspace extent and area, load ranges, a transition model's
one-step error over predicting no change and its open-loop error from recorded starts under recorded actions.
For plans executed open loop several times (the authors' ISRR plans on the real hand, our horseshoe study on the
simulated one) it measures how far the rollouts spread from each other and from the trajectory the model
predicted, also per mm of the planned path.

Smoothness and extent are ``bench_critic/evaluation/instrument.py``'s functions. Its ``learnability`` takes
windows from ``models.evaluate.rollout_windows``, which does not say which episode a window came from; the
windows are drawn here again (same rule: uniform over all windows of regular transitions that fit) with their
episodes, so that intervals resample whole episodes. ``learnability`` (at the end) is the protocol that
``scripts/sim_to_real.py`` and ``scripts/observation_model.py`` share: real data cross-validated over episodes,
simulated data on the scenario's split, optionally on as few transitions as a real fold.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.data.store import Dataset
from bench_critic.evaluation.instrument import smoothness, step_lengths, workspace_extent
from bench_critic.models.evaluate import regular_transitions

HORIZONS = (10, 40, 100)
LOAD_COLUMNS = ("load_left_n", "load_right_n")
AREA_CELL_MM = 2.0


def step_distribution(table: pd.DataFrame, step_s: float) -> dict:
    """``smoothness`` plus quartiles of the step length and the median speed at a control step of ``step_s``."""
    d = step_lengths(table)
    out = smoothness(table)
    p10, p25, p75, p90 = np.percentile(d, [10, 25, 75, 90])
    out.update({"control_step_s": float(step_s), "step_mm_p10": float(p10), "step_mm_p25": float(p25),
                "step_mm_p75": float(p75), "step_mm_p90": float(p90),
                "speed_mm_s_median": float(np.median(d) / step_s), "still_share": float(np.mean(d == 0))})
    return out


def load_ranges(table: pd.DataFrame) -> dict:
    """1st, 50th and 99th percentiles of each load column."""
    out = {}
    for col in LOAD_COLUMNS:
        p1, p50, p99 = np.percentile(table[col].to_numpy(float), [1, 50, 99])
        out[col] = {"p1": float(p1), "p50": float(p50), "p99": float(p99)}
    return out


def visited_area(xy: np.ndarray, cell_mm: float = AREA_CELL_MM) -> float:
    """Area (mm^2) of the ``cell_mm`` grid cells holding at least one of the positions ``xy`` (N, 2)."""
    if len(xy) == 0:
        return 0.0
    cells = np.unique(np.floor(np.asarray(xy, float) / cell_mm).astype(np.int64), axis=0)
    return float(len(cells) * cell_mm**2)


def matched_area(table: pd.DataFrame, n_states: int, rng: np.random.Generator, draws: int = 20,
                 cell_mm: float = AREA_CELL_MM) -> dict:
    """``visited_area`` of ``n_states`` states taken as whole episodes in a random order (the last one cut), over
    ``draws`` orders: the area a system covers with as many recorded states as another has."""
    groups = [g[["x_mm", "y_mm"]].to_numpy(float) for _, g in table.groupby("episode", sort=True)]
    if n_states > sum(len(g) for g in groups):
        raise ValueError(f"matched_area: {n_states} states asked, the table has {sum(len(g) for g in groups)}")
    areas = []
    for _ in range(draws):
        xy = np.concatenate([groups[i] for i in rng.permutation(len(groups))])[:n_states]
        areas.append(visited_area(xy, cell_mm))
    a = np.asarray(areas)
    return {"states": int(n_states), "draws": draws, "cell_mm": cell_mm, "area_mm2_mean": float(a.mean()),
            "area_mm2_min": float(a.min()), "area_mm2_max": float(a.max())}


def workspace_summary(table: pd.DataFrame, cell_mm: float = AREA_CELL_MM) -> dict:
    """``workspace_extent`` (1 mm cells, >= 20 visits), the area of its often-visited cells, and ``visited_area``."""
    w = workspace_extent(table)
    xy = table[["x_mm", "y_mm"]].to_numpy(float)
    return {**w, "often_visited_area_mm2": float(w["cells"] * w["cell_mm"] ** 2), "area_cell_mm": cell_mm,
            "visited_area_mm2": visited_area(xy, cell_mm), "states": int(len(xy))}


@dataclass(frozen=True)
class ModelErrors:
    """A model's squared position errors on held-out episodes, with each value's episode.

    ``step_*``: one per regular transition (model, no change). ``window_*``: (W, H + 1) per open-loop window and
    step, with the no-change predictor (the start state held) and the path length the true object covered.
    """

    step_model_sq: np.ndarray
    step_zero_sq: np.ndarray
    step_episode: np.ndarray
    window_model_sq: np.ndarray
    window_zero_sq: np.ndarray
    window_path_mm: np.ndarray
    window_episode: np.ndarray


def sample_windows(dataset: Dataset, horizon: int, count: int, rng: np.random.Generator):
    """(starts (W, 4), actions (W, H, 2), truth (W, H + 1, 4), episodes (W,)): windows of ``horizon`` regular
    transitions, drawn without replacement uniformly over all that fit (``rollout_windows``' rule)."""
    tr = regular_transitions(dataset)
    bounds = np.flatnonzero(np.r_[True, tr.episodes[1:] != tr.episodes[:-1], True])
    starts = [np.arange(lo, hi - horizon + 1) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
    starts = np.concatenate(starts) if starts else np.zeros(0, int)
    if len(starts) == 0:
        raise ValueError(f"no episode has {horizon} regular transitions for a rollout window")
    pick = np.sort(rng.choice(starts, size=min(count, len(starts)), replace=False))
    idx = pick[:, None] + np.arange(horizon)[None]
    truth = np.concatenate([tr.states[idx], tr.next_states[idx[:, -1:]]], axis=1)
    return tr.states[pick], tr.actions[idx], truth, tr.episodes[pick]


def model_errors(model, held_out: Dataset, horizon: int, windows: int, rng: np.random.Generator) -> ModelErrors:
    """``model``'s one-step and open-loop errors on ``held_out`` (``model.predict`` / ``model.rollout``)."""
    tr = regular_transitions(held_out)
    sq = lambda p, t: np.sum((p[..., :2] - t[..., :2]) ** 2, axis=-1)  # noqa: E731
    starts, actions, truth, eps = sample_windows(held_out, horizon, windows, rng)
    pred = model.rollout(starts, actions)
    steps = np.linalg.norm(np.diff(truth[..., :2], axis=1), axis=-1)
    return ModelErrors(step_model_sq=sq(model.predict(tr.states, tr.actions), tr.next_states),
                       step_zero_sq=sq(tr.states, tr.next_states), step_episode=tr.episodes,
                       window_model_sq=sq(pred, truth), window_zero_sq=sq(truth[:, :1], truth),
                       window_path_mm=np.concatenate([np.zeros((len(steps), 1)), np.cumsum(steps, axis=1)], axis=1),
                       window_episode=eps)


def _stack(parts: list[ModelErrors]) -> ModelErrors:
    return ModelErrors(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in ModelErrors.__dataclass_fields__})


def _cluster_boot(values: dict[str, np.ndarray], episodes: np.ndarray, stat, rng: np.random.Generator,
                  resamples: int) -> np.ndarray:
    """``stat`` of per-episode sums, over ``resamples`` resamplings of whole episodes: (resamples,)."""
    labels, codes = np.unique(episodes, return_inverse=True)
    sums = {k: np.bincount(codes, weights=v, minlength=len(labels)) for k, v in values.items()}
    counts = np.bincount(codes, minlength=len(labels)).astype(float)
    picks = rng.integers(0, len(labels), size=(resamples, len(labels)))
    return stat({k: s[picks].sum(axis=1) for k, s in sums.items()}, counts[picks].sum(axis=1))


def learnability_summary(parts: list[ModelErrors], horizons=HORIZONS, rng: np.random.Generator | None = None,
                         resamples: int = 1000, level: float = 0.95) -> dict:
    """One-step RMSE (model, no change, their ratio) and open-loop RMSE at ``horizons`` over the pooled ``parts``,
    with percentile intervals from resampling whole held-out episodes (windows of one episode overlap)."""
    e = _stack(parts)
    rng = rng or np.random.default_rng(0)
    q = [(1 - level) / 2, (1 + level) / 2]
    rmse = lambda v: float(np.sqrt(np.mean(v)))  # noqa: E731
    boot = _cluster_boot({"m": e.step_model_sq, "z": e.step_zero_sq}, e.step_episode,
                         lambda s, n: np.sqrt(s["m"] / s["z"]), rng, resamples)
    out = {"transitions": int(len(e.step_model_sq)), "episodes": int(len(np.unique(e.step_episode))),
           "one_step_position_rmse_mm": rmse(e.step_model_sq), "zero_change_position_rmse_mm": rmse(e.step_zero_sq),
           "ratio_to_zero_change": rmse(e.step_model_sq) / rmse(e.step_zero_sq),
           "ratio_ci": [float(x) for x in np.quantile(boot, q)], "windows": int(len(e.window_episode)),
           "window_episodes": int(len(np.unique(e.window_episode))), "open_loop": {}}
    for h in horizons:
        if h >= e.window_model_sq.shape[1]:
            raise ValueError(f"horizon {h} is beyond the windows' {e.window_model_sq.shape[1] - 1} steps")
        m, z, p = e.window_model_sq[:, h], e.window_zero_sq[:, h], e.window_path_mm[:, h]
        ci = np.sqrt(np.quantile(_cluster_boot({"m": m}, e.window_episode, lambda s, n: s["m"] / n, rng, resamples), q))
        out["open_loop"][int(h)] = {"position_rmse_mm": rmse(m), "ci": [float(x) for x in ci],
                                    "zero_change_rmse_mm": rmse(z), "path_mm_mean": float(p.mean()),
                                    "rmse_per_path_mm": rmse(m) / float(p.mean()) if p.mean() > 0 else float("nan")}
    out["curve_model_mm"] = np.sqrt(e.window_model_sq.mean(axis=0)).tolist()
    out["curve_zero_mm"] = np.sqrt(e.window_zero_sq.mean(axis=0)).tolist()
    out["curve_path_mm"] = e.window_path_mm.mean(axis=0).tolist()
    return out


def at_path(summary: dict, path_mm: float) -> dict | None:
    """The open-loop RMSE at the first horizon whose windows covered ``path_mm`` of path on average (None if none
    did): errors compared per distance travelled rather than per step."""
    path = np.asarray(summary["curve_path_mm"])
    hits = np.flatnonzero(path >= path_mm)
    if len(hits) == 0:
        return None
    h = int(hits[0])
    return {"horizon": h, "path_mm": float(path[h]), "position_rmse_mm": float(summary["curve_model_mm"][h]),
            "zero_change_rmse_mm": float(summary["curve_zero_mm"][h])}


def episode_folds(episode_ids, folds: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``folds`` disjoint, sorted groups of a random permutation of ``episode_ids`` (sizes differ by at most 1)."""
    ids = np.asarray(sorted(episode_ids))
    if not 2 <= folds <= len(ids):
        raise ValueError(f"episode_folds: {folds} folds of {len(ids)} episodes")
    return [np.sort(f) for f in np.array_split(rng.permutation(ids), folds)]


def instrument_rows(system: str, step_s: float, dataset: Dataset, learn: dict, learn_matched: dict | None = None,
                    area: dict | None = None) -> list[dict]:
    """The instrument of one system as tidy rows (system, figure, value, low, high): ``step_distribution``,
    ``workspace_summary``, ``load_ranges``, ``matched_area`` (``area``) and ``learnability_summary`` results
    (``learn``; ``learn_matched`` for a model trained on fewer transitions). ``low`` / ``high`` hold the figure's
    interval or range where it has one, else NaN."""
    t = dataset.table
    s, w, loads = step_distribution(t, step_s), workspace_summary(t), load_ranges(t)
    rows = [("control step (s)", step_s, None, None), ("transitions", len(t), None, None),
            ("episodes", len(dataset.episode_ids), None, None),
            ("step length median (mm)", s["step_mm_median"], s["step_mm_p25"], s["step_mm_p75"]),
            ("step length 10th / 90th pct (mm)", np.nan, s["step_mm_p10"], s["step_mm_p90"]),
            ("step length 99th pct / max (mm)", np.nan, s["step_mm_p99"], s["step_mm_max"]),
            ("steps without motion (%)", 100 * s["still_share"], None, None),
            ("median speed (mm/s)", s["speed_mm_s_median"], None, None),
            ("steps > 1 mm (%)", 100 * s["large_step_share"], None, None),
            ("squared motion in steps > 1 mm (%)", 100 * s["large_step_sq_share"], None, None),
            ("workspace width, 1st-99th pct (mm)", w["width_mm"], *w["x_mm_p1_p99"]),
            ("workspace height, 1st-99th pct (mm)", w["height_mm"], *w["y_mm_p1_p99"]),
            ("visited area, 2 mm cells (mm^2)", w["visited_area_mm2"], None, None),
            ("often-visited area, 1 mm cells >= 20 visits (mm^2)", w["often_visited_area_mm2"], None, None),
            ("often-visited region: components / largest share", w["components"], w["largest_component_share"], None)]
    if area:
        rows.append((f"visited area at {area['states']} states (mm^2, {area['draws']} draws)", area["area_mm2_mean"],
                     area["area_mm2_min"], area["area_mm2_max"]))
    for col, name in (("load_left_n", "load left"), ("load_right_n", "load right")):
        q = loads[col]
        rows.append((f"{name} median [1st, 99th pct]", q["p50"], q["p1"], q["p99"]))
    for tag, lr in (("", learn), (" (data-matched)", learn_matched)):
        if lr is None:
            continue
        rows += [(f"one-step RMSE model{tag} (mm)", lr["one_step_position_rmse_mm"], None, None),
                 ("one-step RMSE no change (mm)" if not tag else None, lr["zero_change_position_rmse_mm"], None, None),
                 (f"learnability ratio model / no change{tag}", lr["ratio_to_zero_change"], *lr["ratio_ci"])]
        for h, o in lr["open_loop"].items():
            rows += [(f"open-loop RMSE at {h} steps{tag} (mm)", o["position_rmse_mm"], *o["ci"]),
                     (f"open-loop RMSE at {h} steps{tag} / path covered", o["rmse_per_path_mm"], None, None)]
            if not tag:
                rows += [(f"no-change error at {h} steps (mm)", o["zero_change_rmse_mm"], None, None),
                         (f"path covered in {h} steps (mm)", o["path_mm_mean"], None, None)]
    return [{"system": system, "figure": f, "value": float(v), "low": np.nan if lo is None else float(lo),
             "high": np.nan if hi is None else float(hi)} for f, v, lo, hi in rows if f is not None]


# --------------------------------------------------------------------------- repeated open-loop executions


@dataclass(frozen=True)
class Executions:
    """One plan and its open-loop rollouts: the positions (mm) the model predicted, and those each rollout
    visited, row ``t`` of each after ``t`` steps of the plan (a rollout that failed is shorter)."""

    system: str
    plan: str
    variant: str
    planned: np.ndarray  # (N + 1, 2)
    rollouts: tuple[np.ndarray, ...]  # each (L_k, 2)


def parse_authors_results(text: str) -> dict[str, tuple[float, float]]:
    """The authors' per-plan results (``hand_control/plans/results/{naive,robust}.txt``: one line per plan,
    ``<plan>_plan: <% not failed>, <% reached>``) as plan name (without ``_plan``) -> (% not failed, % reached)."""
    out = {}
    for line in text.splitlines():
        if ":" in line:
            name, values = line.split(":", 1)
            not_failed, reached = (float(v) for v in values.split(","))
            out[name.strip().removesuffix("_plan")] = (not_failed, reached)
    return out


def read_isrr_plan(plan_pkl: str | Path, traj_txt: str | Path, system: str = "real") -> Executions:
    """An ISRR plan of ``avishais/t42_autonomous_system`` (``hand_control/plans/ISRR_submission``): the rollouts
    of ``*_plan.pkl`` (a list of (L, 4) arrays x, y, load 1, load 2; read by the restricted unpickler) and the
    predicted trajectory of ``*_traj.txt`` (rows x, y, load 1, load 2, comma-separated)."""
    from bench_critic.real.unpickle import load_restricted

    plan_pkl = Path(plan_pkl)
    rolls = load_restricted(plan_pkl)
    if not isinstance(rolls, list) or not rolls:
        raise ValueError(f"{plan_pkl}: expected a non-empty list of rollouts, got {type(rolls).__name__}")
    out = []
    for k, r in enumerate(rolls):
        a = np.asarray(r)
        if a.ndim != 2 or a.shape[1] < 2 or a.shape[0] < 1 or not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"{plan_pkl}: rollout {k}: expected a numeric (rows, 4) array, got shape {a.shape}")
        out.append(a[:, :2].astype(float))
    traj = np.loadtxt(traj_txt, delimiter=",", ndmin=2)
    if traj.shape[1] < 2 or len(traj) < 2:
        raise ValueError(f"{traj_txt}: expected (rows, 4) predicted states, got shape {traj.shape}")
    name = plan_pkl.name.removesuffix("_plan.pkl")
    return Executions(system, name, name.split("_goal")[0], traj[:, :2].astype(float), tuple(out))


def table_executions(paths: pd.DataFrame, system: str) -> list[Executions]:
    """The plans and rollouts of a planning run's ``paths`` table (kind ``plan`` / ``rollout``, by ``step``)."""
    out = []
    for plan_id, g in paths.groupby("plan_id", sort=True):
        g = g.sort_values(["rollout", "step"], kind="stable")
        kind = g["kind"].astype(str)
        planned = g.loc[kind == "plan", ["x_mm", "y_mm"]].to_numpy(float)
        rolls = tuple(r[["x_mm", "y_mm"]].to_numpy(float)
                      for _, r in g[kind == "rollout"].groupby("rollout", sort=True))
        if len(planned) >= 2 and rolls:
            out.append(Executions(system, str(plan_id), str(g["variant"].iloc[0]), planned, rolls))
    return out


def path_length(xy: np.ndarray) -> np.ndarray:
    """Cumulative path length (mm) along (T, 2) positions: (T,), starting at 0."""
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]


def _rms_spread(points: np.ndarray) -> float:
    """RMS distance of (K, 2) points to their centroid."""
    return float(np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=1))))


def _aligned(ex: Executions) -> list[np.ndarray]:
    """Each rollout shifted so that it starts where the plan does: what the plan did, not the regrasp."""
    return [r - r[0] + ex.planned[0] for r in ex.rollouts]


def without_frozen(ex: Executions, max_frozen_share: float = 0.5) -> tuple[Executions, int]:
    """(``ex`` without the rollouts frozen for more than ``max_frozen_share`` of their rows, how many those were)."""
    kept = tuple(r for r in ex.rollouts if frozen_share(r) <= max_frozen_share)
    if not kept:
        raise ValueError(f"{ex.plan}: every rollout is frozen (a lost camera track)")
    return Executions(ex.system, ex.plan, ex.variant, ex.planned, kept), len(ex.rollouts) - len(kept)


def spread_curve(ex: Executions, aligned: bool = True, max_frozen_share: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(planned path length travelled (T,), RMS spread of the rollouts about their centroid (T,)) at each step
    where at least two rollouts are still running (NaN where fewer are); frozen rollouts left out."""
    ex, _ = without_frozen(ex, max_frozen_share)
    rolls = _aligned(ex) if aligned else list(ex.rollouts)
    n = min(len(ex.planned), max(len(r) for r in rolls))
    spread = np.full(n, np.nan)
    for t in range(n):
        pts = np.array([r[t] for r in rolls if len(r) > t])
        if len(pts) >= 2:
            spread[t] = _rms_spread(pts)
    return path_length(ex.planned)[:n], spread


def frozen_share(xy: np.ndarray) -> float:
    """The longest run of identical consecutive positions, as a share of the rows (1.0: it never moved)."""
    if len(xy) < 2:
        return 1.0
    same = np.all(xy[1:] == xy[:-1], axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, same.astype(int), 0]))
    longest = int(np.max(edges[1::2] - edges[::2])) if len(edges) else 0
    return (longest + 1) / len(xy)


def execution_spread(ex: Executions, slack: int = 2, max_frozen_share: float = 0.5) -> dict:
    """How the rollouts of one plan spread and how far they are from the predicted trajectory.

    A rollout whose position stays identical for more than ``max_frozen_share`` of its rows is a lost
    camera track, not motion (six rollouts of one ISRR plan never change position while the loads do): it is
    counted as ``frozen`` and left out. A rollout is complete when it is at most ``slack`` rows shorter than the
    plan's trajectory (the authors' files hold N - 1 rollout rows for N actions and N + 1 predicted states). The
    final step is the last one all complete rollouts reach. ``aligned`` figures shift each rollout to start where
    the plan does.
    """
    ex, n_frozen = without_frozen(ex, max_frozen_share)
    planned, n_rows = ex.planned, len(ex.planned)
    length = float(path_length(planned)[-1])
    complete = [k for k, r in enumerate(ex.rollouts) if len(r) >= n_rows - slack]
    starts = np.array([r[0] for r in ex.rollouts])
    out = {"system": ex.system, "plan": ex.plan, "variant": ex.variant, "planned_steps": n_rows - 1,
           "planned_path_mm": length, "rollouts": len(ex.rollouts), "frozen": n_frozen, "complete": len(complete),
           "start_spread_mm": _rms_spread(starts) if len(starts) >= 2 else float("nan"),
           "start_offset_mm": float(np.mean(np.linalg.norm(starts - planned[0], axis=1)))}
    for tag, rolls in (("", list(ex.rollouts)), ("_aligned", _aligned(ex))):
        rmse = [float(np.sqrt(np.mean(np.sum((r[:n_rows] - planned[: len(r)]) ** 2, axis=1)))) for r in rolls]
        out[f"rmse_to_plan{tag}_mm"] = float(np.mean(rmse))
        final = final_err = float("nan")
        if complete:
            end = min(min(len(rolls[k]) for k in complete), n_rows) - 1
            pts = np.array([rolls[k][end] for k in complete])
            final_err = float(np.mean(np.linalg.norm(pts - planned[end], axis=1)))
            final = _rms_spread(pts) if len(pts) >= 2 else float("nan")
        out[f"final_spread{tag}_mm"], out[f"final_error{tag}_mm"] = final, final_err
        for key in (f"rmse_to_plan{tag}_mm", f"final_spread{tag}_mm", f"final_error{tag}_mm"):
            out[key.removesuffix("_mm") + "_per_mm"] = out[key] / length if length > 0 else float("nan")
    return out


# --------------------------------------------------------------------------- the sim-to-real studies' protocol
# scripts/sim_to_real.py and scripts/observation_model.py measure the real import beside the simulated hands'
# quick-profile horseshoe data with one learnability protocol.

SIM_SCENARIO, SIM_PROFILE = "scenarios/horseshoe.yaml", "quick"
REAL_STEP_S = 0.4  # the real actor's 2.5 Hz commands (the import's control step)
FOLDS, WINDOWS, SEED = 4, 1000, 1


def learnability(dataset: Dataset, key: str, sc, cache_dir: str | Path, real: bool,
                 matched_transitions: int | None = None) -> dict:
    """``learnability_summary`` of the scenario ``sc``'s transition model on ``dataset`` (data key ``key``), with a
    ``protocol`` line saying how it was trained and scored.

    Real: ``FOLDS``-fold cross-validation over episodes (16 are too few for one split). Simulated: the
    instrument's split (H_model trains, H_critic is held out); with ``matched_transitions`` the model trains on a
    seeded subset of H_model with about that many transitions (the real folds' training size). Models are fitted
    through the artifact cache in ``cache_dir``."""
    from bench_critic.data.store import split_episodes
    from bench_critic.models.fitting import transition_model
    from bench_critic.seeding import generator

    horizon = max(HORIZONS)
    if real:
        parts = []
        for k, held in enumerate(episode_folds(dataset.episode_ids, FOLDS, generator(SEED, "sim-to-real:folds"))):
            train = np.setdiff1d(dataset.episode_ids, held)
            model = transition_model(dataset, key, train, sc.models, SEED, "single", cache_dir, name=f"cv{k}of{FOLDS}")
            parts.append(model_errors(model, dataset.subset(held), horizon, WINDOWS // FOLDS,
                                      generator(SEED, "sim-to-real:windows", k)))
        out = learnability_summary(parts, rng=generator(SEED, "sim-to-real:boot"))
        out["protocol"] = f"{FOLDS}-fold cross-validation over the {len(dataset.episode_ids)} episodes"
        return out
    model_eps, held = split_episodes(dataset.episode_ids, sc.data.split.model_fraction, sc.seed)
    name = "model"
    if matched_transitions:
        sizes = dataset.table.groupby("episode").size()
        order = generator(SEED, "sim-to-real:matched").permutation(model_eps)
        n_eps = int(np.searchsorted(np.cumsum(sizes.loc[order].to_numpy()), matched_transitions)) + 1
        model_eps = np.sort(order[:n_eps])
        name = f"matched{matched_transitions}"
    model = transition_model(dataset, key, model_eps, sc.models, sc.seed, "single", cache_dir, name=name)
    part = model_errors(model, dataset.subset(held), horizon, WINDOWS, generator(SEED, "sim-to-real:windows"))
    out = learnability_summary([part], rng=generator(SEED, "sim-to-real:boot"))
    out["protocol"] = (f"trained on {len(model_eps)} H_model episodes ({int(dataset.subset(model_eps).table.shape[0])} "
                       f"transitions), {len(held)} H_critic episodes held out")
    return out
