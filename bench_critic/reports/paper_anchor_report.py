"""The paper-anchor study's report (:func:`rebuild`): ``README.md`` from ``anchor.csv`` and ``manifest.json``
alone (``scripts/paper_anchor.py`` makes both; ``bench-critic report results/paper`` rebuilds it), with the
statistics of :mod:`bench_critic.reports.paper_anchor`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.reports.common import fmt_interval, fmt_number
from bench_critic.reports.intervals import paired_difference
from bench_critic.reports.paper_anchor import arm_summary, compare_arms
from bench_critic.reports.studies import study_header
from bench_critic.tracking.atomic import atomic_write_text, read_json_object

REPOSITORY = "https://github.com/andrewkimmel/beliefspaceplanning"
ARMS = ("STANDARD", "CRITIC", "H-CRITIC")
# The paper's Fig. 4 text (Sec. V-C-1) and Table I "rollout suc. rate (%)" for goals 1..5.
PAPER_MEANS = {"STANDARD": 17.5, "CRITIC": 42.0, "H-CRITIC": 61.2}
TABLE_I = {"STANDARD": (0, 50, 0, 0, 100), "H-CRITIC": (20, 80, 100, 90, 100)}
COMPARISONS = (("H-CRITIC", "STANDARD"), ("CRITIC", "STANDARD"), ("H-CRITIC", "CRITIC"))
# anchor.csv: one row per plan of a source file (``table_i_goal``: the Table I goal, 1..5, its figure shows).
ANCHOR_COLUMNS = ("set", "arm", "paper_name", "goal", "run", "file", "line", "not_failed_pct", "reached_pct",
                  "table_i_goal")
MARGIN, ALPHA = 10.0, 0.05


def read_anchor(path: str | Path) -> pd.DataFrame:
    """``anchor.csv`` as written: ``table_i_goal`` a nullable integer, the rest as stored."""
    df = pd.read_csv(path, dtype={"table_i_goal": "Int64"})
    missing = [c for c in ANCHOR_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    return df


def _p(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _arm_table(df: pd.DataFrame, arms: list[str], seed: int, paper: dict | None) -> list[str]:
    head = ("| arm | plans | % reached, mean [95 % bootstrap over plans] | paper | % not failed, mean | "
            "rollouts | Wilson [95 %] if rollouts were independent | ICC | design effect | effective n |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for arm in arms:
        a = df[df["arm"] == arm]
        s = arm_summary(a["reached_pct"], seed=seed)
        lines.append(f"| {arm} | {s['n_plans']} | {fmt_number(s['mean'], 2)} "
                     f"{fmt_interval(s['ci_low'], s['ci_high'])} | {fmt_number(paper[arm]) if paper else '--'} | "
                     f"{fmt_number(a['not_failed_pct'].mean())} | {s['n_rollouts']} | "
                     f"{fmt_interval(s['wilson_low'], s['wilson_high'])} | {fmt_number(s['icc'], 2)} | "
                     f"{fmt_number(s['design_effect'], 1)} | {fmt_number(s['effective_n'], 1)} |")
    return lines


def _comparison_rows(df: pd.DataFrame, pairs, seed: int) -> tuple[list[str], list[dict]]:
    lines = ["| comparison | plans | difference (points) [95 % bootstrap] | permutation p | TOST p (+/-10) "
             "[90 % Welch] | equivalent within +/-10? | power at these n | plans per arm for 80 % (simulated; "
             "normal approx.) | verdict |", "|---|---|---|---|---|---|---|---|---|"]
    results = []
    for x, y in pairs:
        r = compare_arms(df[df["arm"] == x]["reached_pct"], df[df["arm"] == y]["reached_pct"], MARGIN, ALPHA, seed)
        needed = f"{r['plans_needed']}" if r["plans_needed"] is not None else "> 1000"
        word = r["verdict"] if r["verdict"] != "equivalent" else "equivalent within +/-10"
        if r["verdict"] == "undecided":
            word += (f" (needs ~{needed} plans per arm)" if r["plans_needed"] is not None
                     else " (needs more than 1000 plans per arm)")
        lines.append(f"| {x} vs {y} | {r['n_a']} vs {r['n_b']} | {fmt_number(r['diff'], 2)} "
                     f"{fmt_interval(r['ci_low'], r['ci_high'])} | {_p(r['p'])} ({r['p_method']}) | "
                     f"{_p(r['tost_p'])} {fmt_interval(r['tost_ci_low'], r['tost_ci_high'])} | "
                     f"{'yes' if r['equivalent'] else 'no'} | {r['power']:.2f} | {needed}; "
                     f"{fmt_number(r['plans_needed_normal'], 0)} | {word} |")
        results.append({"comparison": f"{x} vs {y}", **r})
    return lines, results


def _paired_line(label: str, a: pd.Series, b: pd.Series, seed: int) -> str:
    r = paired_difference(a.to_numpy(float), b.to_numpy(float), seed=seed)
    return (f"| {label} | {r['n_pairs']} | {fmt_number(r['mean_diff'], 2)} "
            f"{fmt_interval(r['ci_low'], r['ci_high'])} | {_p(r['p_value'])} | "
            f"{fmt_number(r['plans_for_power'], 0)} |")


def _undecided_bullets(results: list[dict]) -> list[str]:
    """What the Fig. 4 comparisons leave open, from their numbers."""
    out = []
    for r in results:
        if r["verdict"] != "undecided":
            continue
        needed = f"about {r['plans_needed']}" if r["plans_needed"] is not None else "more than 1000"
        x, y = r["comparison"].split(" vs ")
        out.append(f"- Whether {x} and {y} differ on the horseshoe: {r['diff']:+.2f} points over "
                   f"{r['n_a']} and {r['n_b']} plans, p = {r['p']:.2f}, and at these n the permutation test "
                   f"rejects a difference of this size only {100 * r['power']:.0f} % of the time; it would take "
                   f"{needed} plans per arm. Nor is equivalence within +/-{r['margin']:g} points shown "
                   f"(TOST p = {r['tost_p']:.2f}): undecided, not a tie.")
    return out


def _checks(df: pd.DataFrame) -> list[str]:
    """Whether the files give the paper's numbers: Fig. 4's means and Table I's ten success rates."""
    out = []
    horseshoe = df[df["set"] == "set14c_7"]
    for arm, paper in PAPER_MEANS.items():
        mean = horseshoe[horseshoe["arm"] == arm]["reached_pct"].mean()
        ok = abs(mean - paper) <= 0.05 + 1e-9
        out.append(f"- Fig. 4, {arm}: mean % reached over its {int((horseshoe['arm'] == arm).sum())} plans "
                   f"{mean:.2f}, paper {paper:g}: {'matches' if ok else 'DOES NOT MATCH'}"
                   f"{' (the paper drops the second decimal)' if ok and mean != paper else ''}.")
    t = df[df["table_i_goal"].notna()].sort_values("table_i_goal")
    for arm, paper in TABLE_I.items():
        rows = t[t["arm"] == arm]
        got = tuple(int(v) for v in rows["reached_pct"].round())
        names = ", ".join(f"goal {int(g)} = `{n}`" for g, n in zip(rows["table_i_goal"], rows["paper_name"],
                                                                   strict=True))
        out.append(f"- Table I, {arm}: {got} against the paper's {paper}: "
                   f"{'matches' if got == paper else 'DOES NOT MATCH'} ({names}).")
    return out


def union_note(union: dict) -> str:
    """The README's line on the set14c_7 file that repeats two arms (``union``: the manifest's ``union_check``)."""
    same = "holds exactly" if union["holds_exactly"] else "DOES NOT hold exactly"
    return (f"- `{union['file']}` {same} the {union['plans']} CRITIC and H-CRITIC plans of the two files above "
            f"({union['lines']} lines): a merged copy, not another arm.")


def _other_run_sentence(t: pd.DataFrame, goal: int = 3) -> str:
    """Table I's STANDARD plan of ``goal`` and the other run the files hold for the same goal."""
    shown = t[(t["arm"] == "STANDARD") & (t["table_i_goal"] == goal)]
    if len(shown) != 1:
        return ""
    file_goal = int(shown["goal"].iloc[0])
    other = t[(t["arm"] == "STANDARD") & (t["goal"] == file_goal) & t["table_i_goal"].isna()]
    if other.empty:
        return ""
    return (f" Table I's goal {goal} (goal {file_goal} in the files) shows the STANDARD run that reached "
            f"{shown['reached_pct'].iloc[0]:.0f} %; its other run reached {other['reached_pct'].iloc[0]:.0f} %.")


def report(df: pd.DataFrame, manifest: dict) -> str:
    """The README of the study: ``df`` is ``anchor.csv``; ``manifest`` gives the command, the source commit, the
    seed of every bootstrap and Monte Carlo, and the check of the merged file."""
    seed, commit = int(manifest["seed"]), manifest["repository_commit"]
    notes = [union_note(manifest["union_check"])] if manifest.get("union_check") else []
    h = df[df["set"] == "set14c_7"]
    t = df[df["set"] == "set19c_7"]
    cmp_h, res_h = _comparison_rows(h, COMPARISONS, seed)
    cmp_t, _ = _comparison_rows(t, [("H-CRITIC", "STANDARD")], seed)
    # Fig. 4 if every run index 0..9 was an attempt and a missing one (no plan in time) counted as 0 % reached.
    attempts = max(int(h["run"].max()) + 1, 10)
    padded = pd.concat([h] + [pd.DataFrame({"arm": [arm] * (attempts - int((h["arm"] == arm).sum())),
                                            "reached_pct": 0.0}) for arm in PAPER_MEANS])
    cmp_pad, _ = _comparison_rows(padded, COMPARISONS[:1], seed)
    present = {arm: sorted(int(r) for r in h[h["arm"] == arm]["run"]) for arm in PAPER_MEANS}
    wide = t.pivot_table(index="goal", columns="arm", values="reached_pct", aggfunc="mean")
    both = wide.dropna()
    table = t[t["table_i_goal"].notna()].pivot_table(index="table_i_goal", columns="arm", values="reached_pct")
    odd = df[df["reached_pct"] > df["not_failed_pct"]]
    odd_names = ", ".join(f"`{n}` {nf:g} / {r:g}" for n, nf, r in
                          zip(odd["paper_name"], odd["not_failed_pct"], odd["reached_pct"], strict=True))
    pcts = np.r_[df["reached_pct"].to_numpy(), df["not_failed_pct"].to_numpy()]
    whole = int(np.isclose(pcts / 10, np.round(pcts / 10)).sum())
    nonzero = int(((table["H-CRITIC"] - table["STANDARD"]) != 0).sum())
    iccs = [arm_summary(g["reached_pct"], seed=seed)["icc"] for _, g in df.groupby(["set", "arm"])]
    icc = f"{np.nanmin(iccs):.2f}-{np.nanmax(iccs):.2f}"
    lines = [
        *study_header(manifest, "The paper's own numbers, re-analysed"),
        f"Source: {manifest.get('repository', REPOSITORY)} at commit `{commit}` (files and sha256 under `sources` "
        "in `manifest.json`, one row per plan in `anchor.csv`). Analysis: `bench_critic/reports/paper_anchor.py`, "
        f"bootstraps and Monte Carlo seeded with {seed}; this README rebuilds from those two files with "
        "`bench-critic report`.",
        "",
        "Each source line is one plan: `<name>: <% not failed>, <% reached>` over the rollouts (10 by the paper) "
        "of its planned path. Success is \"% reached\". The rollouts of one plan follow one path, so they are "
        "clustered, not "
        f"independent (intra-plan correlation {icc} below): **the plan is the unit**. Means and intervals are "
        "over plans, and the plans of two arms are independent (different planners, each with its own runs), "
        "so comparisons are unpaired: the difference of means with a percentile bootstrap that resamples plans "
        "within each arm, a two-sided permutation p-value of |difference| (every split enumerated where there "
        "are at most 200,000, else 20,000 seeded random splits), a TOST "
        "equivalence test (two one-sided Welch t tests) at +/-10 points, the power of the permutation test at "
        "5 % when plans are redrawn from each arm's own plans at its n, and the plans per arm it needs for "
        "80 % power at the observed effect (power at the observed effect only restates the p-value; the plans "
        "needed are the useful number). Verdict: better / worse if p < 0.05, else equivalent within "
        "+/-10 if TOST shows it, else undecided.",
        "",
        "## Do the files give the paper's numbers?",
        "",
        *_checks(df),
        *notes,
        "",
        "## Fig. 4, the horseshoe (set14c_7, one goal)",
        "",
        *_arm_table(h, list(ARMS), seed, PAPER_MEANS),
        "",
        *cmp_h,
        "",
        "Plans present by run index: " + "; ".join(f"{a} {v}" for a, v in present.items()) + f". If every run "
        f"index 0..{attempts - 1} was an attempt and the missing ones found no plan in time (the paper rolls out "
        "only plans found within the limit, so its rates are over solved plans) and counted as 0 % reached, the "
        "arms read " + ", ".join(f"{a} {padded[padded['arm'] == a]['reached_pct'].mean():.1f} %"
                                 for a in PAPER_MEANS) + ", and:",
        "",
        *cmp_pad,
        "",
        "## Table I, five random goals (set19c_7)",
        "",
        "`set19c_7/results/naive_goal.txt` holds STANDARD, `naive_withCriticCost.txt` H-CRITIC (its plans are "
        "`..._withCriticSeq_...`, the critic with action history) over 16 goals (0..15), each planned in up to "
        f"two runs: {int((t['arm'] == 'STANDARD').sum())} STANDARD and {int((t['arm'] == 'H-CRITIC').sum())} "
        "H-CRITIC plans. The figures in `results/inPaper` (Fig. 7 and Table I) are byte-identical to the result "
        "figures of ten of those plans (column `table_i_goal` of `anchor.csv`): Table I shows 5 of the 16 goals and, "
        "per goal and arm, one plan of the two runs. Also there: `results/summary.csv` (one run per goal and arm, "
        "picked by the authors' script for a high % reached and a low tracking error, with RMSE and path length), "
        "`stats/naive.txt` (unlabelled per-plan planner statistics of STANDARD), empty "
        "`naive_withCriticPredict.txt` and `naive_withCriticThreshold.txt`, each plan's path, trajectory and "
        "rollouts (`*_plan.txt`, `*_traj.txt`, `*_plan.pkl`) and a `bu/` backup of four rollout files; none is "
        "used here.",
        "",
        "All plans, unpaired:",
        "",
        *_arm_table(t, ["STANDARD", "H-CRITIC"], seed, None),
        "",
        *cmp_t,
        "",
        "Paired by goal (`paired_difference` of `bench_critic/reports/intervals.py`: BCa interval over goals, "
        "exact sign-flip p, pairs a paired t test needs for 80 % power):",
        "",
        "| data | pairs | H-CRITIC - STANDARD (points) [95 % BCa] | sign-flip p | pairs for 80 % power |",
        "|---|---|---|---|---|",
        _paired_line("all goals with both arms, each arm's mean over its runs", both["H-CRITIC"], both["STANDARD"],
                     seed),
        _paired_line("Table I's five plans per arm", table["H-CRITIC"], table["STANDARD"], seed),
        "",
        f"Table I's own five pairs differ by {(table['H-CRITIC'] - table['STANDARD']).mean():.0f} points on average; "
        f"{nonzero} of them differ at all, so no sign-flip test on them can go below p = 2/2^{nonzero} = "
        f"{2 / 2**nonzero:.4g}. Over the {len(both)} goals with plans of both arms the difference shrinks to "
        f"{(both['H-CRITIC'] - both['STANDARD']).mean():.1f} points." + _other_run_sentence(t),
        "",
        "## What these data cannot decide",
        "",
        *_undecided_bullets(res_h),
        "- Anything beyond one goal and one obstacle set (Fig. 4), or beyond plans that found a solution in time: "
        "plans that failed to plan are not in the files, and the rates are conditional on a plan.",
        "- The rollout count behind each percentage: the paper says 10; the authors' evaluation drops rollouts "
        "that did not start at the start pose, so some percentages may be over fewer. "
        f"{whole} of the {2 * len(df)} percentages are whole tenths, as 10 rollouts give (0, 50 and 100 % fit fewer "
        "as well). The rollout-level Wilson intervals and ICCs above assume 10.",
        f"- The two percentages are computed separately by the authors' evaluation (not failed: the rollout ran "
        f"nearly the planned path's length; reached: its last position lies within the goal radius), so a plan "
        f"can have more % reached than % not failed: {len(odd)} plan(s) here ({odd_names or 'none'}); "
        "they are kept as given.",
        "- Real hand against simulation: the paper's Fig. 4 caption and Sec. V-C-1 put the horseshoe numbers in the "
        "physics-engine simulation; its real-hand demonstration reports no success rates, so nothing here is "
        "about the real hand.",
        "",
    ]
    return "\n".join(lines)


def rebuild(out_dir: str | Path) -> str:
    """Write ``out_dir/README.md`` from ``anchor.csv`` and ``manifest.json`` there (every statistic recomputed,
    seeded: a few seconds) and return its text: what ``bench-critic report`` calls for this study."""
    out = Path(out_dir)
    manifest = read_json_object(out / "manifest.json", f"paper_anchor study manifest in {out}")
    text = report(read_anchor(out / "anchor.csv"), manifest)
    atomic_write_text(out / "README.md", text)
    return text
