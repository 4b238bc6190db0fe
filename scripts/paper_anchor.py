"""The paper's own numbers, re-analysed (issue 23, item 1): its per-plan results from the authors' repository.

    python scripts/paper_anchor.py --git-dir /work/.mirror/andrewkimmel+beliefspaceplanning/repo \\
        --commit 52ca4920b9682394e3ce7786fa0075a9fe4d6ddd --out results/paper

reads, from a clone (a bare git directory is enough) of github.com/andrewkimmel/beliefspaceplanning at
``--commit``, the result files of the Fig. 4 horseshoe (``rollout_node/set/set14c_7``) and of Table I
(``rollout_node/set/set19c_7/results``), one line per plan, and writes under ``--out``: ``anchor.csv`` (one row
per plan), ``sources.json`` (repository, path, commit and sha256 of each file read) and ``README.md`` (the
analysis of bench_critic/reports/paper_anchor.py: per arm, per comparison, the verdicts and what the data
cannot decide). Only these per-plan numbers are carried over; the repository has no licence, no code is copied.
"""

from __future__ import annotations

import argparse
import hashlib
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.reports.common import fmt_interval, fmt_number
from bench_critic.reports.intervals import paired_difference
from bench_critic.reports.paper_anchor import arm_summary, compare_arms, parse_results
from bench_critic.tracking.atomic import atomic_write, atomic_write_json, atomic_write_text

REPOSITORY = "https://github.com/andrewkimmel/beliefspaceplanning"
SET_DIR = "rollout_node/set"
# (set, arm, file under SET_DIR): the paper's arm names for the authors' planner modes.
SOURCES = (("set14c_7", "STANDARD", "set14c_7/naive_goal.txt"),
           ("set14c_7", "CRITIC", "set14c_7/naive_withCriticCost_noHistory.txt"),
           ("set14c_7", "H-CRITIC", "set14c_7/naive_withCriticCost_withCriticSeq.txt"),
           ("set19c_7", "STANDARD", "set19c_7/results/naive_goal.txt"),
           ("set19c_7", "H-CRITIC", "set19c_7/results/naive_withCriticCost.txt"))
# The paper's Fig. 4 text (Sec. V-C-1) and Table I "rollout suc. rate (%)" for goals 1..5.
PAPER_MEANS = {"STANDARD": 17.5, "CRITIC": 42.0, "H-CRITIC": 61.2}
TABLE_I = {"STANDARD": (0, 50, 0, 0, 100), "H-CRITIC": (20, 80, 100, 90, 100)}
# Table I's figures in set19c_7/results/inPaper by arm, and the prefix of that arm's plan names before "_goal":
# the plan each figure shows is the one whose results/ figure is the same blob.
IN_PAPER = {"STANDARD": ("naive_goal{k}.png", "naive"),
            "H-CRITIC": ("naive_withCriticCost_goal{k}.png", "naive_withCriticCost_withCriticSeq")}
# A set14c_7 file that should only repeat the CRITIC and H-CRITIC lines: checked, not analysed.
UNION = "set14c_7/naive_withCriticCost.txt"
COMPARISONS = (("H-CRITIC", "STANDARD"), ("CRITIC", "STANDARD"), ("H-CRITIC", "CRITIC"))
COLUMNS = ("set", "arm", "paper_name", "goal", "run", "file", "line", "not_failed_pct", "reached_pct",
           "table_i_goal")
MARGIN, ALPHA = 10.0, 0.05


def git(git_dir: Path, *args: str) -> bytes:
    """Output of ``git --git-dir=git_dir args``; SystemExit with git's message when it fails."""
    r = subprocess.run(["git", f"--git-dir={git_dir}", *args], capture_output=True)
    if r.returncode:
        raise SystemExit(f"git {' '.join(args)}: {r.stderr.decode().strip()}")
    return r.stdout


def table_i_plans(git_dir: Path, commit: str) -> dict[str, int]:
    """Plan name -> Table I goal (1..5) for the plans whose figure is the one in ``results/inPaper``."""
    listing = git(git_dir, "ls-tree", "-r", commit, f"{SET_DIR}/set19c_7/results/").decode().splitlines()
    blobs = {}
    for row in listing:
        meta, path = row.split("\t", 1)
        blobs[path.removeprefix(f"{SET_DIR}/set19c_7/results/")] = meta.split()[2]
    out = {}
    for arm, (figure, prefix) in IN_PAPER.items():
        for k in range(1, 6):
            blob = blobs.get(f"inPaper/{figure.format(k=k)}")
            match = [p for p, b in blobs.items() if b == blob and "/" not in p and p.startswith(prefix + "_goal")]
            if len(match) != 1:
                raise SystemExit(f"Table I goal {k} ({arm}): {len(match)} plan figures match "
                                 f"inPaper/{figure.format(k=k)}")
            out[match[0].removesuffix(".png")] = k
    return out


def read_sources(git_dir: Path, commit: str) -> tuple[pd.DataFrame, list[dict]]:
    """The plans of every source file at ``commit`` and each file's provenance."""
    in_table = table_i_plans(git_dir, commit)
    rows, sources = [], []
    for set_name, arm, rel in SOURCES:
        path = f"{SET_DIR}/{rel}"
        data = git(git_dir, "show", f"{commit}:{path}")
        sources.append({"repository": REPOSITORY, "path": path, "commit": commit, "set": set_name, "arm": arm,
                        "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)})
        for p in parse_results(data.decode("utf-8"), path):
            rows.append({"set": set_name, "arm": arm, "paper_name": p.name, "goal": p.goal, "run": p.run,
                         "file": path, "line": p.line, "not_failed_pct": p.not_failed_pct,
                         "reached_pct": p.reached_pct,
                         "table_i_goal": in_table.get(p.name) if set_name == "set19c_7" else None})
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    df["table_i_goal"] = pd.array([r["table_i_goal"] for r in rows], dtype="Int64")
    return df, sources


def union_check(git_dir: Path, commit: str, df: pd.DataFrame, sources: list[dict]) -> str:
    """Whether ``UNION`` holds exactly the horseshoe's CRITIC and H-CRITIC plans; records it in ``sources``."""
    path = f"{SET_DIR}/{UNION}"
    data = git(git_dir, "show", f"{commit}:{path}")
    sources.append({"repository": REPOSITORY, "path": path, "commit": commit, "set": "set14c_7", "arm": None,
                    "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
                    "note": "checked to repeat the CRITIC and H-CRITIC files; not analysed"})
    got = {(p.name, p.not_failed_pct, p.reached_pct) for p in parse_results(data.decode("utf-8"), path)}
    h = df[(df["set"] == "set14c_7") & df["arm"].isin(["CRITIC", "H-CRITIC"])]
    want = set(zip(h["paper_name"], h["not_failed_pct"], h["reached_pct"], strict=True))
    same = "holds exactly" if got == want else "DOES NOT hold exactly"
    return (f"- `{UNION}` {same} the {len(want)} CRITIC and H-CRITIC plans of the two files above "
            f"({len(got)} lines): a merged copy, not another arm.")


def _pct(x: float, d: int = 1) -> str:
    return fmt_number(x, d)


def _p(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def arm_table(df: pd.DataFrame, arms: list[str], seed: int, paper: dict | None) -> list[str]:
    head = ("| arm | plans | % reached, mean [95 % bootstrap over plans] | paper | % not failed, mean | "
            "rollouts | Wilson [95 %] if rollouts were independent | ICC | design effect | effective n |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for arm in arms:
        a = df[df["arm"] == arm]
        s = arm_summary(a["reached_pct"], seed=seed)
        lines.append(f"| {arm} | {s['n_plans']} | {_pct(s['mean'], 2)} {fmt_interval(s['ci_low'], s['ci_high'])} | "
                     f"{_pct(paper[arm]) if paper else '--'} | {_pct(a['not_failed_pct'].mean())} | "
                     f"{s['n_rollouts']} | {fmt_interval(s['wilson_low'], s['wilson_high'])} | "
                     f"{fmt_number(s['icc'], 2)} | {fmt_number(s['design_effect'], 1)} | "
                     f"{fmt_number(s['effective_n'], 1)} |")
    return lines


def comparison_rows(df: pd.DataFrame, pairs, seed: int) -> tuple[list[str], list[dict]]:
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
        lines.append(f"| {x} vs {y} | {r['n_a']} vs {r['n_b']} | {_pct(r['diff'], 2)} "
                     f"{fmt_interval(r['ci_low'], r['ci_high'])} | {_p(r['p'])} ({r['p_method']}) | "
                     f"{_p(r['tost_p'])} {fmt_interval(r['tost_ci_low'], r['tost_ci_high'])} | "
                     f"{'yes' if r['equivalent'] else 'no'} | {r['power']:.2f} | {needed}; "
                     f"{fmt_number(r['plans_needed_normal'], 0)} | {word} |")
        results.append({"comparison": f"{x} vs {y}", **r})
    return lines, results


def paired_line(label: str, a: pd.Series, b: pd.Series, seed: int) -> str:
    r = paired_difference(a.to_numpy(float), b.to_numpy(float), seed=seed)
    return (f"| {label} | {r['n_pairs']} | {_pct(r['mean_diff'], 2)} {fmt_interval(r['ci_low'], r['ci_high'])} | "
            f"{_p(r['p_value'])} | {fmt_number(r['plans_for_power'], 0)} |")


def undecided_bullets(results: list[dict]) -> list[str]:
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


def checks(df: pd.DataFrame) -> list[str]:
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
        got = tuple(rows["reached_pct"].round().astype(int))
        names = ", ".join(f"goal {int(g)} = `{n}`" for g, n in zip(rows["table_i_goal"], rows["paper_name"],
                                                                   strict=True))
        out.append(f"- Table I, {arm}: {got} against the paper's {paper}: "
                   f"{'matches' if got == paper else 'DOES NOT MATCH'} ({names}).")
    return out


def report(df: pd.DataFrame, commit: str, command: str, seed: int, notes: list[str]) -> tuple[str, list[dict]]:
    h = df[df["set"] == "set14c_7"]
    t = df[df["set"] == "set19c_7"]
    cmp_h, res_h = comparison_rows(h, COMPARISONS, seed)
    cmp_t, res_t = comparison_rows(t, [("H-CRITIC", "STANDARD")], seed)
    # Fig. 4 if every run index 0..9 was an attempt and a missing one (no plan in time) counted as 0 % reached.
    attempts = max(int(h["run"].max()) + 1, 10)
    padded = pd.concat([h] + [pd.DataFrame({"arm": [arm] * (attempts - int((h["arm"] == arm).sum())),
                                            "reached_pct": 0.0}) for arm in PAPER_MEANS])
    cmp_pad, _ = comparison_rows(padded, COMPARISONS[:1], seed)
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
    other_std = t[(t["arm"] == "STANDARD") & (t["goal"] == 8)]
    iccs = [arm_summary(g["reached_pct"], seed=seed)["icc"] for _, g in df.groupby(["set", "arm"])]
    icc = f"{np.nanmin(iccs):.2f}-{np.nanmax(iccs):.2f}"
    lines = [
        "# The paper's own numbers, re-analysed",
        "",
        f"Command: `{command}`  ",
        f"Source: {REPOSITORY} at commit `{commit}` (files and sha256 in `sources.json`, one row per plan in "
        "`anchor.csv`). Analysis: `bench_critic/reports/paper_anchor.py`, bootstraps and Monte Carlo seeded "
        f"with {seed}.",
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
        *checks(df),
        *notes,
        "",
        "## Fig. 4, the horseshoe (set14c_7, one goal)",
        "",
        *arm_table(h, ["STANDARD", "CRITIC", "H-CRITIC"], seed, PAPER_MEANS),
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
        *arm_table(t, ["STANDARD", "H-CRITIC"], seed, None),
        "",
        *cmp_t,
        "",
        "Paired by goal (`paired_difference` of `bench_critic/reports/intervals.py`: BCa interval over goals, "
        "exact sign-flip p, pairs a paired t test needs for 80 % power):",
        "",
        "| data | pairs | H-CRITIC - STANDARD (points) [95 % BCa] | sign-flip p | pairs for 80 % power |",
        "|---|---|---|---|---|",
        paired_line("all goals with both arms, each arm's mean over its runs", both["H-CRITIC"], both["STANDARD"],
                    seed),
        paired_line("Table I's five plans per arm", table["H-CRITIC"], table["STANDARD"], seed),
        "",
        f"Table I's own five pairs differ by {(table['H-CRITIC'] - table['STANDARD']).mean():.0f} points on average; "
        f"{nonzero} of them differ at all, so no sign-flip test on them can go below p = 2/2^{nonzero} = "
        f"{2 / 2**nonzero:.4g}. Over the {len(both)} goals with plans of both arms the difference shrinks to "
        f"{(both['H-CRITIC'] - both['STANDARD']).mean():.1f} points. Table I's goal 3 (goal 8 in the files) shows "
        "the STANDARD run that reached 0 %; its other run reached "
        f"{other_std[other_std['table_i_goal'].isna()]['reached_pct'].iloc[0]:.0f} %.",
        "",
        "## What these data cannot decide",
        "",
        *undecided_bullets(res_h),
        "- Anything beyond one goal and one obstacle set (Fig. 4), or beyond plans that found a solution in time: "
        "plans that failed to plan are not in the files, and the rates are conditional on a plan.",
        "- The rollout count behind each percentage: the paper says 10; the authors' evaluation drops rollouts "
        "that did not start at the start pose, so some percentages may be over fewer. "
        f"{whole} of the {2 * len(df)} percentages are whole tenths, as 10 rollouts give (0, 50 and 100 % fit fewer "
        "as well). The rollout-level Wilson intervals and ICCs above assume 10.",
        f"- The two percentages are computed separately by the authors' evaluation (not failed: the rollout ran "
        f"nearly the planned path's length; reached: its last position lies within the goal radius), so a plan "
        f"can have more % reached than % not failed: {len(odd)} plan(s) here ({odd_names}); "
        "they are kept as given.",
        "- Real hand against simulation: the paper's Fig. 4 caption and Sec. V-C-1 put the horseshoe numbers in the "
        "physics-engine simulation; its real-hand demonstration reports no success rates, so nothing here is "
        "about the real hand.",
        "",
    ]
    return "\n".join(lines), res_h + res_t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--git-dir", type=Path, required=True, help="a clone of andrewkimmel/beliefspaceplanning")
    ap.add_argument("--commit", required=True, help="the commit to read (a full sha is recorded)")
    ap.add_argument("--out", type=Path, default=Path("results/paper"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    commit = git(args.git_dir, "rev-parse", "--verify", f"{args.commit}^{{commit}}").decode().strip()
    df, sources = read_sources(args.git_dir, commit)
    command = "python scripts/paper_anchor.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    notes = [union_check(args.git_dir, commit, df, sources)]
    md, _ = report(df, commit, command, args.seed, notes)
    atomic_write(args.out / "anchor.csv", lambda p: df.to_csv(p, index=False))
    atomic_write_json(args.out / "sources.json", {"repository": REPOSITORY, "commit": commit, "files": sources})
    atomic_write_text(args.out / "README.md", md)
    print(f"wrote {len(df)} plans from {len(sources)} files to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
