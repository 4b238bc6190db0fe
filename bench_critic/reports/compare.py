"""One results database across runs (``bench-critic compare RUN_DIR... --out DIR``).

Every finished planning run directory (its stored tables and manifest) becomes rows of one table, one row per
(run, variant), keyed by hand, scenario, planner, cost, critic, profile and commit, as OMPL's benchmark database
keys its runs: plans and solved plans, the rollout success rate (a plan's share of rollouts that reached the goal,
an unsolved plan 0, averaged over plans) with a percentile bootstrap over plans, the RMSE of the successful
rollouts, the path length of the solved plans, the median time to the first solution, and the variant's paired
difference from its run's STANDARD (BCa interval over plan pairs, sign-flip permutation p-value,
``planning_stats.paired_comparison``; for a family of layouts, the layout-clustered difference of its ``family`` table,
``reports/family.py``, with its verdict). ``comparison.csv`` / ``.parquet`` hold the table, ``README.md`` the
leaderboard: one table per (scenario, hand, profile), variants by success.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.plan_names import DEFAULT_PLANNER, SOLVED, STANDARD, shorthand
from bench_critic.reports.common import fmt_interval, fmt_number
from bench_critic.reports.costs import costs_markdown, run_costs
from bench_critic.reports.intervals import bootstrap_mean_ci
from bench_critic.reports.planning_stats import paired_comparison
from bench_critic.tracking.atomic import atomic_write_text
from bench_critic.tracking.rundir import read_manifest
from bench_critic.tracking.schemas import PLANS, ROLLOUTS
from bench_critic.tracking.tables import read_table, write_table

FAMILY = "family"  # a family run's verdict table (reports/planning.py writes it)

PLANNING_KINDS = ("planning", "plan_ranking")
KEYS = ["scenario", "hand", "planner", "variant", "cost", "critic", "profile", "commit"]
COLUMNS = [*KEYS, "run", "plans", "solved", "rollouts", "success_pct", "success_ci_low", "success_ci_high",
           "rmse_mm", "path_length_mm", "median_time_to_first_s", "diff_pts", "diff_ci_low", "diff_ci_high",
           "p_value", "verdict", "layouts"]


def _variant_keys(resolved: dict) -> dict[str, tuple[str, str]]:
    """variant name -> (cost name, critic or '') from a resolved scenario as its manifest stores it: a shorthand
    name, or the variant's name, cost and critic (read as stored: no registry is asked)."""
    out = {}
    for v in resolved["planning"]["variants"]:
        spec = shorthand(v) if isinstance(v, str) else v
        cost = spec["cost"]
        out[spec["name"]] = (cost if isinstance(cost, str) else cost["name"], spec.get("critic") or "")
    return out


def run_rows(run_dir: str | Path) -> list[dict]:
    """The comparison rows of one finished planning run (ValueError when it is not one); intervals and tests are
    seeded with the run's seed, as its own report's are (so the numbers agree)."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    if manifest.get("status") != "complete":
        raise ValueError(f"{run_dir}: the run is not complete (status {manifest.get('status')!r})")
    if manifest.get("kind") not in PLANNING_KINDS:
        raise ValueError(f"{run_dir}: a {manifest.get('kind')!r} run, not a planning run")
    resolved, seed = manifest["resolved"], int(manifest.get("seed", 0))
    plans = read_table(run_dir / PLANS.name, PLANS)
    rollouts = read_table(run_dir / ROLLOUTS.name, ROLLOUTS)
    rate = rollouts.assign(success=rollouts["success"].astype(bool)).groupby("plan_id")["success"].mean()
    paired = paired_comparison(plans, rollouts, seed=seed).set_index("variant")
    family = run_dir / f"{FAMILY}.parquet"  # a family of layouts: its report's layout-clustered difference and verdict
    clustered = read_table(run_dir / FAMILY).set_index("variant") if family.is_file() else None
    if clustered is not None:
        paired = clustered.rename(columns={"diff_pts": "success_diff_pts"})
    variants = _variant_keys(resolved)
    base = {"scenario": manifest["scenario"], "hand": resolved["hand"]["model"],
            # runs made before the planner registry held only the tree planner, recorded without its name
            "planner": (resolved["planning"].get("planner") or {}).get("name", DEFAULT_PLANNER),
            "profile": manifest["profile"],
            "commit": str((manifest.get("git") or {}).get("commit") or "")[:8], "run": str(run_dir)}
    rows = []
    for variant, p in plans.groupby("variant", sort=False):
        solved = p[p["status"] == SOLVED]
        r = rollouts[rollouts["plan_id"].isin(p["plan_id"])]
        per_plan = 100 * p["plan_id"].map(rate).fillna(0.0).to_numpy(float)
        mean, lo, hi, _ = bootstrap_mean_ci(per_plan, seed=seed)
        good = r[r["success"].astype(bool)]["rmse_mm"]
        d = paired.loc[variant] if variant in paired.index else None
        cost, critic = variants.get(str(variant), ("", ""))
        rows.append({**base, "variant": str(variant), "cost": cost, "critic": critic, "plans": len(p),
                     "solved": len(solved), "rollouts": len(r), "success_pct": mean, "success_ci_low": lo,
                     "success_ci_high": hi, "rmse_mm": float(good.mean()) if len(good) else np.nan,
                     "path_length_mm": float(solved["path_length_mm"].mean()) if len(solved) else np.nan,
                     "median_time_to_first_s": float(solved["time_to_first_s"].median()) if len(solved) else np.nan,
                     "diff_pts": np.nan if d is None else float(d["success_diff_pts"]),
                     "diff_ci_low": np.nan if d is None else float(d["ci_low_pts"]),
                     "diff_ci_high": np.nan if d is None else float(d["ci_high_pts"]),
                     "p_value": np.nan if d is None else float(d["p_value"]),
                     "verdict": "" if d is None or clustered is None else str(d["verdict"]),
                     "layouts": 0 if clustered is None else int(clustered["n_layouts"].max())})
    return rows


def compare(run_dirs) -> tuple[pd.DataFrame, list[str]]:
    """(the comparison table of every planning run among ``run_dirs``, a note per directory left out)."""
    rows, skipped = [], []
    for run_dir in run_dirs:
        try:
            rows += run_rows(run_dir)
        except (ValueError, OSError) as err:
            skipped.append(str(err))
        except KeyError as err:
            skipped.append(f"{run_dir}: its manifest lacks {err}")
    return pd.DataFrame(rows, columns=COLUMNS), skipped


def _p(p: float) -> str:
    return "--" if not np.isfinite(p) else "< 0.001" if p < 0.001 else fmt_number(p, 3)


def _baseline(t: pd.DataFrame) -> str:
    """The variant a run's differences are taken from: the one without a difference (STANDARD where it is there,
    else the run's first variant, as reports/planning_stats.paired_comparison chooses)."""
    base = t[~np.isfinite(t["diff_pts"].astype(float))]["variant"]
    return str(base.iloc[0]) if len(base) == 1 else STANDARD


def leaderboard(table: pd.DataFrame, skipped: list[str], command: str) -> str:
    """The markdown leaderboard of a comparison table."""
    lines = ["# Results: every committed planning run in one table", "",
             f"Generated by `{command}` (bench_critic/reports/compare.py) from the runs' stored tables and "
             "manifests; the whole table is `comparison.csv`. Success: a plan's share of rollouts that reached the "
             "goal (an unsolved plan 0), mean over plans with a 95 % percentile bootstrap over plans; the "
             "difference from the run's STANDARD (or, in a run without it, its first variant) is paired by goal "
             "and plan seed (95 % BCa interval over pairs, two-sided sign-flip permutation p); in a family of "
             "layouts (`planning.family`) the interval and p are the family report's, clustered by layout "
             "(bootstrap over layouts, permutation of layouts' signs), with its "
             "verdict (better, worse, equivalent within its margin by TOST, or undecided). RMSE over successful "
             "rollouts, path length over solved plans.", ""]
    for (scenario, hand, profile), t in table.groupby(["scenario", "hand", "profile"], sort=True):
        t = t.sort_values("success_pct", ascending=False, kind="stable")
        layouts = int(t["layouts"].max())
        lines += [f"## {scenario} ({hand} hand, {profile} profile, planner {t['planner'].iloc[0]}, commit "
                  f"{', '.join(sorted(set(t['commit'])))}{f', {layouts} layouts' if layouts else ''})", "",
                  "| variant | cost | critic | plans (solved) | success (%) [95 %] | "
                  f"minus {_baseline(t)} (points) [95 %] | p | RMSE (mm) | path length (mm) | median time to first "
                  "solution (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in t.to_dict("records"):
            diff = ("--" if not np.isfinite(r["diff_pts"]) else
                    f"{fmt_number(r['diff_pts'])} {fmt_interval(r['diff_ci_low'], r['diff_ci_high'])}"
                    + (f", {r['verdict']}" if r["verdict"] else ""))
            lines.append(f"| {r['variant']} | {r['cost']} | {r['critic'] or '--'} | {r['plans']} ({r['solved']}) | "
                         f"{fmt_number(r['success_pct'])} {fmt_interval(r['success_ci_low'], r['success_ci_high'])} "
                         f"| {diff} | {_p(r['p_value'])} | "
                         f"{fmt_number(r['rmse_mm'], 2)} | {fmt_number(r['path_length_mm'])} | "
                         f"{fmt_number(r['median_time_to_first_s'], 2)} |")
        lines.append("")
    if skipped:
        lines += ["Left out (not finished planning runs):", "", *[f"- {s}" for s in skipped], ""]
    return "\n".join(lines)


def write_comparison(run_dirs, out: str | Path, command: str) -> pd.DataFrame:
    """Write ``comparison.{parquet,csv}`` and the ``README.md`` leaderboard into ``out``; return the table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table, skipped = compare(run_dirs)
    if table.empty:
        raise ValueError("no finished planning run among the directories given" +
                         "".join(f"; {s}" for s in skipped[:3]))
    write_table(table, out / "comparison")
    costs = "\n".join(costs_markdown(run_costs(run_dirs)))
    atomic_write_text(out / "README.md", leaderboard(table, skipped, command) + "\n" + costs)
    return table
