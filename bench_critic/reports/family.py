"""The verdict over a family of layouts (``planning.family``): each arm against the baseline over every layout's
plan pairs, with the layouts as clusters.

A plan's value is the share of its rollouts that reached the goal (0 unsolved); a pair is two variants' plans of
one goal and plan seed; a layout is one seeded placement of the scenario's goals (``problem.json`` records each
goal's). Layouts, not pairs, are the independent units of a family: the pairs of one layout share its geometry.
So the interval resamples layouts and then pairs within each (a two-stage bootstrap), the permutation test flips
the sign of whole layouts, and the equivalence test (TOST at +/- ``margin`` points) runs on the layouts' mean
differences. Each arm ends as one of ``paper_anchor.VERDICTS``: better, worse, equivalent within the margin, or
undecided with the pairs (at the same pairs per layout) a decision would need. Beside it, the between-layout
spread of the difference: does the verdict depend on the layout?
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from bench_critic.plan_names import STANDARD
from bench_critic.reports.common import fmt_interval, fmt_number
from bench_critic.reports.intervals import bootstrap_mean_ci, intra_cluster_correlation, paired_difference
from bench_critic.reports.paper_anchor import verdict
from bench_critic.reports.planning_stats import plan_rates

MARGIN_PTS = 10.0


def layouts_of(problems: dict[int, dict]) -> dict[int, int]:
    """Goal -> layout of a run's problems (``reports.planning.read_problems``); {} when none records a layout."""
    return {g: int(p["layout"]) for g, p in problems.items() if "layout" in p}


def paired_tost(differences, margin: float, alpha: float = 0.05, min_se: float = 0.0) -> dict:
    """Two one-sided t tests that the mean of ``differences`` (paired differences, or clusters' mean differences)
    lies within (-margin, margin): ``p`` (the larger one-sided p), the 1 - 2 alpha t interval (``ci_low/high``:
    equivalence is shown exactly when it lies inside the margins), ``df`` and ``equivalent`` (p < alpha). Non-finite
    values are dropped. Without any spread the t interval is undefined and equivalence is not shown (p NaN): unlike
    ``paper_anchor.tost_welch``, which takes such a mean as known, because identical differences over a family's
    few layouts (every plan of both arms succeeding, say) say more about too few units than about none varying.
    ``min_se``: a floor under the standard error (a family passes its pairs' own standard error: with few layouts,
    layout means that happen to vary less than their pairs' noise predicts would otherwise give too narrow an
    interval)."""
    d = np.asarray(differences, dtype=float).ravel()
    d = d[np.isfinite(d)]
    out = {"diff": float(d.mean()) if len(d) else float("nan"), "margin": float(margin), "p": float("nan"),
           "ci_low": float("nan"), "ci_high": float("nan"), "df": float("nan"), "equivalent": False}
    if len(d) < 2:
        return out
    mean, se, df = float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))), len(d) - 1
    se = max(se, float(min_se)) if se > 0 else se
    if se == 0:
        out.update(ci_low=mean, ci_high=mean, df=float(df))
        return out
    p = max(float(stats.t.sf((mean + margin) / se, df)), float(stats.t.cdf((mean - margin) / se, df)))
    half = float(stats.t.ppf(1 - alpha, df) * se)
    out.update(p=p, ci_low=mean - half, ci_high=mean + half, df=float(df), equivalent=bool(p < alpha))
    return out


def clustered_bootstrap_ci(values, clusters, level: float = 0.95, resamples: int = 4000,
                           seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean of ``values`` with a two-stage percentile bootstrap, seeded with ``seed``: each
    replicate draws the clusters with replacement, then within each drawn cluster its values with replacement, and
    takes the mean of everything drawn. Non-finite values are dropped; NaN interval with fewer than two clusters."""
    v = np.asarray(values, dtype=float).ravel()
    labels = np.asarray(clusters, dtype=object).ravel().astype(str)
    if len(labels) != len(v):
        raise ValueError(f"clustered_bootstrap_ci: {len(labels)} cluster labels for {len(v)} values")
    keep = np.isfinite(v)
    v, labels = v[keep], labels[keep]
    mean = float(v.mean()) if len(v) else float("nan")
    names, codes = np.unique(labels, return_inverse=True)
    if len(names) < 2:
        return mean, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(names), size=(resamples, len(names)))
    times = np.stack([np.bincount(row, minlength=len(names)) for row in picks])  # (resamples, clusters)
    total, count = np.zeros(resamples), np.zeros(resamples)
    for c in range(len(names)):
        group = v[codes == c]
        reps = times[:, c] * len(group)
        owner = np.repeat(np.arange(resamples), reps)
        total += np.bincount(owner, weights=group[rng.integers(0, len(group), reps.sum())], minlength=resamples)
        count += reps
    alpha = 1 - level
    low, high = np.quantile(total / count, [alpha / 2, 1 - alpha / 2])
    return mean, float(low), float(high)


def paired_pairs(plans: pd.DataFrame, rollouts: pd.DataFrame, layouts: dict[int, int]) -> pd.DataFrame:
    """One row per (goal, plan seed) with its ``layout`` and one column per variant: the plan's success (%)."""
    per_plan = plan_rates(plans, rollouts)
    wide = per_plan.pivot_table(index=["goal", "plan_seed"], columns="variant", values="rate", aggfunc="first")
    wide = 100 * wide.reindex(columns=list(dict.fromkeys(plans["variant"].astype(str))))
    wide = wide.reset_index()
    wide.insert(0, "layout", wide["goal"].map(lambda g: layouts.get(int(g), -1)).astype(int))
    return wide


def _pairs_needed(diff: float, sd_layouts: float, per_layout: float, margin: float, alpha: float,
                  power: float) -> tuple[float, float]:
    """Pairs (at ``per_layout`` pairs per layout) for ``power`` to reject "no difference" at ``alpha`` against
    ``diff``, and to show equivalence within ``margin`` if the difference is ``diff``: normal approximations over
    layouts with the layouts' spread ``sd_layouts``. NaN where not applicable (no difference; outside the margin)."""
    if not (np.isfinite(sd_layouts) and sd_layouts > 0):
        return float("nan"), float("nan")
    differ = float("nan")
    if diff != 0:
        z = stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)
        differ = float(max(2, np.ceil((z * sd_layouts / abs(diff)) ** 2)) * per_layout)
    same = float("nan")
    if abs(diff) < margin:
        z = stats.norm.ppf(1 - alpha) + stats.norm.ppf((1 + power) / 2 if diff == 0 else power)
        same = float(max(2, np.ceil((z * sd_layouts / (margin - abs(diff))) ** 2)) * per_layout)
    return np.ceil(differ), np.ceil(same)


def family_comparison(plans: pd.DataFrame, rollouts: pd.DataFrame, layouts: dict[int, int],
                      margin: float = MARGIN_PTS, alpha: float = 0.05, power: float = 0.8,
                      seed: int = 0) -> pd.DataFrame:
    """Each variant against the baseline (STANDARD, else the first variant) over every layout's pairs.

    Columns: ``variant``, ``baseline``, ``n_layouts``, ``n_pairs``; ``diff_pts`` (mean paired difference in
    success, points) with the layout-clustered two-stage bootstrap interval (``ci_low_pts``, ``ci_high_pts``);
    ``p_value`` (sign-flip permutation test flipping whole layouts' differences, exact up to 16 layouts);
    ``p_pairs`` and ``pairs_ci_low/high_pts`` (the same with the pairs taken as independent: what ignoring the
    layouts would claim); the TOST at +/- ``margin`` on the layouts' mean differences (``tost_p``,
    ``tost_ci_low/high_pts``, the 90 % interval, ``equivalent``); ``verdict`` (one of ``paper_anchor.VERDICTS``);
    ``pairs_to_differ`` / ``pairs_to_equate`` (pairs for ``power`` to show a difference of this size / equivalence
    at it, at this run's pairs per layout) and ``pairs_needed`` (the smaller, for an undecided row); the
    between-layout spread: ``layout_sd_pts`` (SD of the layouts' mean differences), ``tau_pts`` (the estimated SD
    of the layouts' true differences, within-layout noise removed), ``layout_min_pts`` / ``layout_max_pts``,
    ``layouts_better`` / ``layouts_worse`` (layouts whose mean difference is above / below 0), ``icc`` (the
    correlation of the differences within a layout) and ``heterogeneity_p`` (one-way ANOVA: do the layouts'
    differences differ?).
    """
    wide = paired_pairs(plans, rollouts, layouts)
    baseline, others = _arms(wide)
    rows = []
    for v in others:
        both = wide[["layout", v, baseline]].dropna()
        d = (both[v] - both[baseline]).to_numpy(float)
        lay = both["layout"].to_numpy(int)
        ids = np.unique(lay)
        groups = [d[lay == k] for k in ids]
        means = np.array([g.mean() for g in groups])
        diff, lo, hi = clustered_bootstrap_ci(d, lay, seed=seed)
        flipped = paired_difference(np.array([g.sum() for g in groups]), np.zeros(len(groups)), seed=seed)
        loose = paired_difference(both[v].to_numpy(float), both[baseline].to_numpy(float), seed=seed)
        # The layouts' mean differences, their standard error never below the pairs' own (taken as independent).
        pair_se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0
        tost = paired_tost(means, margin, alpha, min_se=pair_se)
        sd = float(means.std(ddof=1)) if len(means) > 1 else float("nan")
        # The within-layout noise in a layout's mean; not estimable with one pair per layout (tau NaN then).
        within = np.mean([g.var(ddof=1) / len(g) for g in groups if len(g) > 1]) if len(d) > len(ids) else np.nan
        tau = float(np.sqrt(max(0.0, sd**2 - within))) if np.isfinite(sd) and np.isfinite(within) else float("nan")
        try:
            het = float(stats.f_oneway(*groups).pvalue) if len(groups) > 1 and len(d) > len(groups) else float("nan")
        except ValueError:
            het = float("nan")
        # The layouts' spread as the TOST takes it: never below what the pairs' own noise gives a layout's mean.
        floor_sd = pair_se * np.sqrt(len(ids)) if np.isfinite(sd) else sd
        to_differ, to_equate = _pairs_needed(diff, max(sd, floor_sd) if np.isfinite(sd) else sd,
                                             len(d) / max(len(ids), 1), margin, alpha, power)
        says = verdict(diff, flipped["p_value"], tost["equivalent"], alpha)
        needed = np.nanmin([to_differ, to_equate]) if says == "undecided" and (
            np.isfinite(to_differ) or np.isfinite(to_equate)) else float("nan")
        length, length_lo, length_hi, n_length, time_ratio = _length_and_time(plans, layouts, v, baseline, seed)
        rows.append({"variant": v, "baseline": baseline, "n_layouts": len(ids), "n_pairs": len(d),
                     "diff_pts": diff, "ci_low_pts": lo, "ci_high_pts": hi, "p_value": flipped["p_value"],
                     "p_pairs": loose["p_value"], "pairs_ci_low_pts": loose["ci_low"],
                     "pairs_ci_high_pts": loose["ci_high"], "tost_p": tost["p"], "tost_ci_low_pts": tost["ci_low"],
                     "tost_ci_high_pts": tost["ci_high"], "equivalent": bool(tost["equivalent"]), "margin_pts": margin,
                     "verdict": says, "pairs_to_differ": to_differ, "pairs_to_equate": to_equate,
                     "pairs_needed": float(needed), "layout_sd_pts": sd, "tau_pts": tau,
                     "layout_min_pts": float(means.min()) if len(means) else float("nan"),
                     "layout_max_pts": float(means.max()) if len(means) else float("nan"),
                     "layouts_better": int((means > 0).sum()), "layouts_worse": int((means < 0).sum()),
                     "icc": intra_cluster_correlation(d, lay)["icc"], "heterogeneity_p": het,
                     "length_pairs": n_length, "length_diff_pct": length, "length_ci_low_pct": length_lo,
                     "length_ci_high_pct": length_hi, "plan_time_ratio": time_ratio})
    return pd.DataFrame(rows)


def _length_and_time(plans: pd.DataFrame, layouts: dict[int, int], v: str, baseline: str,
                     seed: int) -> tuple[float, float, float, int, float]:
    """Over the pairs both of whose plans are solved: the mean of the variant's planned path length relative to the
    baseline's (per cent, 100 (len_v / len_base - 1)) with the layout-clustered interval, the pairs, and the ratio of
    the median planning times (variant / baseline) over the same pairs."""
    if not {"status", "path_length_mm", "plan_time_s"} <= set(plans.columns):
        return float("nan"), float("nan"), float("nan"), 0, float("nan")
    solved = plans[plans["status"].astype(str) == "solved"]
    wide = solved.pivot_table(index=["goal", "plan_seed"], columns="variant",
                              values=["path_length_mm", "plan_time_s"], aggfunc="first")
    if ("path_length_mm", v) not in wide.columns or ("path_length_mm", baseline) not in wide.columns:
        return float("nan"), float("nan"), float("nan"), 0, float("nan")
    both = wide[[("path_length_mm", v), ("path_length_mm", baseline), ("plan_time_s", v),
                 ("plan_time_s", baseline)]].dropna()
    if not len(both):
        return float("nan"), float("nan"), float("nan"), 0, float("nan")
    rel = 100 * (both[("path_length_mm", v)] / both[("path_length_mm", baseline)] - 1).to_numpy(float)
    lay = np.array([layouts.get(int(g), -1) for g, _ in both.index])
    mean, lo, hi = clustered_bootstrap_ci(rel, lay, seed=seed)
    ratio = float(both[("plan_time_s", v)].median() / both[("plan_time_s", baseline)].median())
    return mean, lo, hi, len(both), ratio


def _arms(wide: pd.DataFrame) -> tuple[str, list[str]]:
    """The baseline of a wide pair table (STANDARD where it is there, else its first variant) and the others."""
    variants = [c for c in wide.columns if c not in ("layout", "goal", "plan_seed")]
    baseline = STANDARD if STANDARD in variants else variants[0]
    return baseline, [v for v in variants if v != baseline]


def layout_differences(plans: pd.DataFrame, rollouts: pd.DataFrame, layouts: dict[int, int],
                       seed: int = 0) -> pd.DataFrame:
    """One row per (variant, layout) against the baseline: ``n_pairs``, the layout's mean success of the variant and
    the baseline (%), ``diff_pts`` with a bootstrap interval over that layout's pairs (``ci_low/high_pts``)."""
    wide = paired_pairs(plans, rollouts, layouts)
    baseline, others = _arms(wide)
    rows = []
    for v in others:
        for layout, part in wide[["layout", v, baseline]].dropna().groupby("layout"):
            d = (part[v] - part[baseline]).to_numpy(float)
            mean, lo, hi, n = bootstrap_mean_ci(d, seed=seed)
            rows.append({"variant": v, "baseline": baseline, "layout": int(layout), "n_pairs": n,
                         "success_pct": float(part[v].mean()), "baseline_pct": float(part[baseline].mean()),
                         "diff_pts": mean, "ci_low_pts": lo, "ci_high_pts": hi})
    return pd.DataFrame(rows, columns=["variant", "baseline", "layout", "n_pairs", "success_pct", "baseline_pct",
                                       "diff_pts", "ci_low_pts", "ci_high_pts"])


def family_markdown(family: pd.DataFrame, per_layout: pd.DataFrame) -> list[str]:
    """The report's section on the family: the verdict table, the spread table and what they mean."""
    if not len(family):
        return []
    base, margin = family["baseline"].iloc[0], fmt_number(family["margin_pts"].iloc[0], 0)
    lines = ["## Across layouts", "",
             f"{int(family['n_layouts'].max())} seeded layouts of the scenario's goals (`planning.family`; each goal's "
             f"layout in `problem.json`). Each arm against {base} over every layout's plan pairs (same goal, planner "
             "seed and rollout seeds), with the layouts as clusters: the mean difference in success with a two-stage "
             "bootstrap interval (layouts resampled, then pairs within each), a sign-flip permutation p flipping "
             f"whole layouts, and a TOST at +/- {margin} points on the layouts' mean differences (its 90 % interval; "
             "its standard error never below the pairs' own, taken as independent). "
             "Verdict: better / worse where p < 0.05, else equivalent where the TOST shows it, else undecided with "
             "the pairs (at this run's pairs per layout, normal approximation) that would decide it. The pairs "
             "taken as independent (last columns) show what ignoring the layouts would claim.", "",
             f"| variant | layouts | pairs | success - {base} (points) | 95 % CI, layouts then pairs | p (layouts "
             f"flipped) | TOST 90 % CI | TOST p | verdict | pairs needed | p, pairs independent | 95 % CI, pairs |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in family.iterrows():
        needed = "" if not np.isfinite(r["pairs_needed"]) else f"{int(r['pairs_needed'])}"
        lines.append(f"| {r['variant']} | {r['n_layouts']} | {r['n_pairs']} | {fmt_number(r['diff_pts'])} | "
                     f"{fmt_interval(r['ci_low_pts'], r['ci_high_pts'])} | {fmt_number(r['p_value'], 3)} | "
                     f"{fmt_interval(r['tost_ci_low_pts'], r['tost_ci_high_pts'])} | {fmt_number(r['tost_p'], 3)} | "
                     f"{r['verdict']} | {needed} | {fmt_number(r['p_pairs'], 3)} | "
                     f"{fmt_interval(r['pairs_ci_low_pts'], r['pairs_ci_high_pts'])} |")
    lines += ["", "Between-layout spread of the difference (is the verdict problem-dependent?): the SD of the layouts' "
              "mean differences, the estimated SD of their true differences (tau: the within-layout noise removed), "
              "their range, how many layouts favour each side, the within-layout correlation of the differences and "
              "a one-way ANOVA of the differences across layouts.", "",
              "| variant | SD over layouts (points) | tau (points) | range (points) | layouts better / worse | "
              "within-layout correlation | heterogeneity p |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in family.iterrows():
        lines.append(f"| {r['variant']} | {fmt_number(r['layout_sd_pts'])} | {fmt_number(r['tau_pts'])} | "
                     f"{fmt_number(r['layout_min_pts'])} to {fmt_number(r['layout_max_pts'])} | "
                     f"{r['layouts_better']} / {r['layouts_worse']} | {fmt_number(r['icc'], 2)} | "
                     f"{fmt_number(r['heterogeneity_p'], 3)} |")
    lines += ["", f"Planned path length against {base} over the pairs both of whose plans are solved (per cent, "
              "100 (length / baseline's - 1), mean with the layouts-then-pairs interval) and the median planning time "
              f"over the same pairs as a ratio to {base}'s (this run's machine and load):", "",
              f"| variant | pairs solved by both | path length vs {base} (%) | 95 % CI, layouts then pairs | "
              f"planning time / {base}'s (medians) |", "| --- | --- | --- | --- | --- |"]
    for _, r in family.iterrows():
        lines.append(f"| {r['variant']} | {r['length_pairs']} | {fmt_number(r['length_diff_pct'])} | "
                     f"{fmt_interval(r['length_ci_low_pct'], r['length_ci_high_pct'])} | "
                     f"{fmt_number(r['plan_time_ratio'], 2)} |")
    lines += ["", f"Per layout (success - {base}, points, 95 % bootstrap interval over the layout's pairs):", "",
              "| layout | " + " | ".join(family["variant"].astype(str)) + " |",
              "| --- | " + " | ".join("---" for _ in range(len(family))) + " |"]
    for layout in sorted(per_layout["layout"].unique()):
        cells = []
        for v in family["variant"]:
            r = per_layout[(per_layout["layout"] == layout) & (per_layout["variant"] == v)]
            r = r.iloc[0] if len(r) else None
            cells.append("NA" if r is None else f"{fmt_number(r['diff_pts'])} "
                         f"{fmt_interval(r['ci_low_pts'], r['ci_high_pts'])} (n {r['n_pairs']})")
        lines.append(f"| {layout} | " + " | ".join(cells) + " |")
    return [*lines, ""]
