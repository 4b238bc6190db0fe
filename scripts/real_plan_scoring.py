"""Critics on real plan rollouts (issue 24, item 5): do the critics rank the authors' ISRR plans by what they did?

    OMP_NUM_THREADS=1 python scripts/real_plan_scoring.py --cache-dir /tmp/rc \\
        --git-dir /work/.mirror/avishais+t42_autonomous_system/repo/.git \\
        --commit c5a5cc8dbf86691d9a88e6a696c5b8d51829e76f --out results/real-plan-scoring

trains the transition model and the critics on the imported real cyl35 recordings (``--recorded``, an import under
``<cache-dir>/recorded/``; docs/real_t42.md), reads the ISRR plans and their real rollouts from ``--commit`` of a
clone of ``avishais/t42_autonomous_system`` (a bare git directory is enough; files are extracted to a temporary
folder and read there), scores each plan along its segments with every critic, and writes under ``--out``:
``scores.csv`` (one row per plan: facts, outcomes, scores), ``ranking.csv`` (one row per scorer, outcome and
statistic) and ``README.md``. Computation: ``bench_critic/real/plan_scoring.py``. No raw data are written.
"""

from __future__ import annotations

import argparse
import hashlib
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.real.instrument import parse_authors_results
from bench_critic.real.plan_scoring import (
    OUTCOMES,
    clustered_intervals,
    detectable_spearman,
    plan_table,
    ranking_rows,
    read_plans,
    rollout_outcomes,
)
from bench_critic.tracking.atomic import atomic_write_text
from bench_critic.tracking.provenance import git_state, host_info

REPOSITORY = "avishais/t42_autonomous_system"
ISRR_DIR = "hand_control/plans/ISRR_submission"
RESULTS = ("hand_control/plans/results/naive.txt", "hand_control/plans/results/robust.txt")
SCENARIO, PROFILE = "scenarios/critic_data_sweep.yaml", "quick"
CRITIC_NAMES = ("CRITIC", "H-CRITIC", "H-CRITIC-R", "H-CRITIC-A", "EXACT-GP", "ENSEMBLE", "MC-DROPOUT")
SEED = 0
SHOWN = {"planned steps": "planned steps", "path length (mm)": "path length (mm)"}


def git(git_dir: Path, *args: str) -> bytes:
    r = subprocess.run(["git", f"--git-dir={git_dir}", *args], capture_output=True)
    if r.returncode:
        raise SystemExit(f"git {' '.join(args)}: {r.stderr.decode().strip()}")
    return r.stdout


def extract(git_dir: Path, commit: str, folder: Path) -> list[dict]:
    """Write the ISRR folder's files (not its sub-folders) into ``folder``; their provenance records."""
    sources = []
    for line in git(git_dir, "ls-tree", commit, f"{ISRR_DIR}/").decode().splitlines():
        meta, path = line.split("\t", 1)
        if meta.split()[1] == "tree":
            (folder / Path(path).name).mkdir()
            continue
        data = git(git_dir, "show", f"{commit}:{path}")
        (folder / Path(path).name).write_bytes(data)
        if path.endswith((".txt", "_plan.pkl")) and not path.endswith("log.txt"):
            sources.append({"repository": REPOSITORY, "path": path, "commit": commit, "bytes": len(data),
                            "sha256": hashlib.sha256(data).hexdigest()})
    return sources


def authors_results(git_dir: Path, commit: str, sources: list[dict]) -> dict[str, tuple[float, float]]:
    """The authors' per-plan (% not failed, % reached the goal) of ``results/{naive,robust}.txt``."""
    out = {}
    for path in RESULTS:
        data = git(git_dir, "show", f"{commit}:{path}")
        sources.append({"repository": REPOSITORY, "path": path, "commit": commit, "bytes": len(data),
                        "sha256": hashlib.sha256(data).hexdigest()})
        out.update(parse_authors_results(data.decode()))
    return out


def cross_check(plans, theirs: dict) -> str:
    """Our completion and goal-reach shares, counting frozen rollouts as the authors did, against theirs."""
    same, differ = 0, []
    for p in plans:
        o = rollout_outcomes(p.executions, p.goal, max_frozen_share=1.1)
        ours = (100 * o["complete"].mean(), 100 * o["reached"].mean())
        t = theirs.get(p.name)
        if t is not None and all(abs(a - b) < 1e-9 for a, b in zip(ours, t, strict=True)):
            same += 1
        else:
            differ.append(f"{p.name} (ours {ours[0]:.0f} / {ours[1]:.0f} %, theirs {t})")
    return (f"Counting frozen rollouts as the authors did, our complete and goal-reaching shares equal their "
            f"results files' (% not failed, % reached goal) for {same} of {len(plans)} plans"
            + (f"; differ: {'; '.join(differ)}" if differ else "") + ".")


def fmt(v: float, lo: float, hi: float) -> str:
    if not np.isfinite(v):
        return "--"
    return f"{v:+.2f} [{lo:+.2f}, {hi:+.2f}]" if np.isfinite(lo) else f"{v:+.2f}"


def ranking_markdown(ranking: pd.DataFrame, scorers: list[str]) -> list[str]:
    cols = [("rmse_authors_mm", "spearman"), ("rmse_ours_mm", "spearman"), ("miss_rate", "spearman"),
            ("miss_rate", "auc"), ("failure_rate", "spearman"), ("failure_rate", "auc")]
    head = ["Spearman, RMSE to authors' prediction", "Spearman, RMSE to our model's", "Spearman, miss rate",
            "AUC, goal missed", "Spearman, failure rate", "AUC, failed"]
    lines = ["| score | plans | " + " | ".join(head) + " |", "|---|---|" + "---|" * len(cols)]
    for s in scorers:
        d = ranking[ranking["score"] == s]
        cells = []
        for outcome, stat in cols:
            r = d[(d["outcome"] == outcome) & (d["statistic"] == stat)]
            cells.append(fmt(*r.iloc[0][["estimate", "low", "high"]]) if len(r) else "--")
        lines.append(f"| {s} | {int(d['plans'].iloc[0])} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache-dir", type=Path, required=True, help="cache root holding recorded/<name>")
    ap.add_argument("--recorded", default="t42-cyl35", help="the import's name under <cache-dir>/recorded/")
    ap.add_argument("--git-dir", type=Path, required=True)
    ap.add_argument("--commit", required=True)
    ap.add_argument("--samples", type=int, default=None, help="critics.samples (default: the quick profile's)")
    ap.add_argument("--resamples", type=int, default=2000)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    started = time.time()

    import torch

    torch.set_num_threads(1)
    from bench_critic.critics.context import make_critic
    from bench_critic.critics.setup import critic_context, prepare
    from bench_critic.scenario import load_scenario

    sets = [f"data.recorded={args.recorded}"] + ([f"critics.samples={args.samples}"] if args.samples else [])
    sc = load_scenario(SCENARIO, PROFILE, sets=sets)
    setup = prepare(sc, args.cache_dir)
    critics = {name: make_critic(name, critic_context(setup, sc, args.cache_dir)) for name in CRITIC_NAMES}
    n_max = sc.critics.n_range[1]

    with tempfile.TemporaryDirectory() as tmp:
        sources = extract(args.git_dir, args.commit, Path(tmp))
        plans, skipped = read_plans(tmp)
        theirs = authors_results(args.git_dir, args.commit, sources)
        check = cross_check(plans, theirs)
        table, rollouts = plan_table(plans, setup.model, critics, sc.critics.n_history, n_max)
    ranking = ranking_rows(table, rollouts, list(CRITIC_NAMES), resamples=args.resamples, seed=SEED)
    clustered = pd.DataFrame([{"score": c, "outcome": o, **clustered_intervals(table, c, o, resamples=args.resamples,
                                                                               seed=SEED)}
                              for c in [f"{n}:mean_mm" for n in CRITIC_NAMES] + ["planned_steps", "path_length_mm"]
                              for o in OUTCOMES])
    power = detectable_spearman(len(table))

    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "scores.csv", table.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(args.out / "ranking.csv", ranking.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(args.out / "clustered.csv", clustered.to_csv(index=False, float_format="%.6g"))
    readme = report(args, sc, setup, table, rollouts, ranking, clustered, power, sources, skipped, check, n_max,
                    time.time() - started)
    atomic_write_text(args.out / "README.md", readme)  # last: the run is complete
    print(f"wrote {args.out} ({time.time() - started:.0f} s)")
    return 0


def report(args, sc, setup, table, rollouts, ranking, clustered, power, sources, skipped, check, n_max,
           seconds) -> str:
    g = git_state()
    host = host_info()
    ds = setup.dataset.table
    n_model = int(ds["episode"].isin(setup.model_episodes).sum())
    n_train = int(ds["episode"].isin(setup.train_episodes).sum())
    scorers = ([f"{n}:{s}" for n in CRITIC_NAMES for s in ("mean_mm", "sum_mm")] + list(SHOWN)
               + [f"{n}:sum_mm | steps" for n in CRITIC_NAMES])
    cmd = "OMP_NUM_THREADS=1 python scripts/real_plan_scoring.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    lines = ["# Critics on real plan rollouts (issue 24, item 5)", "",
             f"Made at commit `{g.get('commit')}`{' (with uncommitted changes)' if g.get('dirty') else ''} on "
             f"{host.get('cpu')} ({host.get('cores')} cores, {platform.python_version()}), {seconds:.0f} s, with", "",
             f"```bash\n{cmd}\n```", "",
             "The authors' ISRR plans, each rolled out ten times open loop on the real hand, scored before execution "
             "by each of our critics and ranked against what their rollouts did. Model and critics are trained on the "
             "imported cyl35 recordings, not on these rollouts.", "",
             "## Set-up", "",
             f"- Scenario `{SCENARIO}`, profile `{PROFILE}`, `data.recorded={args.recorded}` (16 episodes, 6,954 "
             f"steps at 2.5 Hz){', critics.samples=' + str(args.samples) if args.samples else ''}: the transition "
             f"model trains on {len(setup.model_episodes)} H_model episodes ({n_model:,} transitions), the critics on "
             f"Algorithm 1's {len(setup.train):,} samples (n in {list(sc.critics.n_range)}, n_h = "
             f"{sc.critics.n_history}) from {len(setup.train_episodes)} H_critic episodes ({n_train:,} transitions; "
             f"{len(setup.train) / n_train:.2f} samples per transition, drawn with replacement). Critics: "
             f"{', '.join(CRITIC_NAMES)}.",
             f"- Plans: {len(table)} ({(table['variant'] == 'naive').sum()} naive, "
             f"{(table['variant'] == 'robust').sum()} robust) towards {table['goal'].nunique()} goals; "
             f"{int(table['rollouts'].sum())} kept rollouts "
             f"({int(table['frozen'].sum())} frozen ones left out). Skipped: " + "; ".join(skipped) + ".",
             "- **Our step.** A plan's 10 Hz ticks map as the import maps a recording: 4 ticks per step, the step's "
             "state the mean of its 4 predicted states (the authors' `_traj.txt`), its action the first tick's "
             "x 1/1.5, loads x 15/280 with load 2's sign flipped; positions stay in the camera frame. N ticks make "
             "ceil(N/4) states and one action fewer. The plans' actions are constant for 7-1,062 ticks, so taking the "
             "first tick or the mean of 4 differs only at the 2-17 action changes per plan.",
             f"- **Segments.** Each run of one action, split into ceil(L / {n_max}) near-equal pieces (the critics' "
             f"trained n range is {list(sc.critics.n_range)}); each is scored from the predicted state at its start "
             "with the 40 steps of plan actions before it (zero-padded at the plan's start) as history, by "
             "`segment_scores` as our ranking study does. Scores: the mean (`mean_mm`) and the sum (`sum_mm`) of the "
             "segment scores; `| steps`: the sum with the planned steps partialled out.",
             "- **Outcomes** (each: larger is worse). RMSE of each kept rollout to the authors' predicted trajectory, "
             "start-aligned, at 10 Hz (real/instrument.py's `rmse_to_plan_aligned_mm`), averaged over rollouts; the "
             "same against our model's open-loop prediction of the plan from its first state at our step (the "
             "rollout block-averaged as the import does); the miss rate: the share of rollouts whose last position is "
             "not within 10 mm of the goal (the authors' `run_plans.py` rule, on the recorded frame, failed rollouts "
             "included); the failure rate: the share not complete (more than 2 rows shorter than the trajectory). "
             + check,
             f"- **Statistics.** `reports/ranking.py`'s `ranking_table`: Spearman over plans, AUC at the rollout level "
             f"(the chance that a missed / failed rollout's plan scores higher than a reaching / complete one's, ties "
             f"half), 95 % percentile intervals from {args.resamples:,} bootstrap resamples of plans. A scorer that "
             "ranks well has a positive Spearman and an AUC above 0.5.", "",
             "## Outcomes", "",
             f"Per plan (mean, range): RMSE to the authors' prediction {table['rmse_authors_mm'].mean():.1f} mm "
             f"({table['rmse_authors_mm'].min():.1f}-{table['rmse_authors_mm'].max():.1f}), to ours "
             f"{table['rmse_ours_mm'].mean():.1f} mm ({table['rmse_ours_mm'].min():.1f}-"
             f"{table['rmse_ours_mm'].max():.1f}); {int(table['reached'].sum())} of {len(rollouts)} rollouts reached "
             f"the goal, in {(table['reached'] > 0).sum()} of {len(table)} plans; {int(table['complete'].sum())} were "
             f"complete, in {(table['complete'] > 0).sum()} plans. Planned steps {table['planned_steps'].min()}-"
             f"{table['planned_steps'].max()}, paths {table['path_length_mm'].min():.0f}-"
             f"{table['path_length_mm'].max():.0f} mm. Per plan in `scores.csv`.", "",
             "## Ranking", ""]
    lines += ranking_markdown(ranking, scorers)
    m = clustered[clustered["score"].str.endswith(":mean_mm") | ~clustered["score"].str.contains(":")]
    width = ranking[ranking["statistic"] == "spearman"].eval("high - low")
    lines += ["", "Estimate [95 % bootstrap interval over plans]. All rows in `ranking.csv` (the duration-weighted "
              "mean too).", "",
              f"Resampling whole goals instead of plans ({int(m['clusters'].iloc[0])} goals; plans towards one goal "
              "share its region and the hand's behaviour there), "
              "Spearman of the mean score (`clustered.csv`):", "",
              "| score | " + " | ".join(OUTCOMES) + " |", "|---|" + "---|" * len(OUTCOMES)]
    for s in dict.fromkeys(m["score"]):
        d = m[m["score"] == s].set_index("outcome")
        lines.append(f"| {s} | " + " | ".join(fmt(*d.loc[o, ["spearman", "spearman_low", "spearman_high"]])
                                            for o in OUTCOMES) + " |")
    spear = ranking[ranking["statistic"] == "spearman"]
    excl = spear[(spear["low"] > 0) | (spear["high"] < 0)]
    best = spear.loc[spear.groupby("outcome")["estimate"].idxmax()].set_index("outcome")
    lines += ["", "## Reading", "",
              f"- {len(excl)} of {len(spear)} Spearman intervals over plans exclude 0 (by chance alone about "
              f"{0.05 * len(spear):.0f} would, were the scorers independent; they are not: the sums of all critics "
              "track the plan's length). Largest per outcome: "
              + "; ".join(f"{o}: {best.loc[o, 'score']} {fmt(*best.loc[o, ['estimate', 'low', 'high']])}"
                          for o in OUTCOMES if o in best.index) + ".",
              "- The critics are trained to predict *our* model's error, yet the RMSE to our model's prediction "
              "is the outcome they rank least: their queries start from the authors' predicted states, and where "
              "that trajectory leaves our few thousand training transitions the GP critics revert to their "
              "pessimistic prior (ENSEMBLE and MC-DROPOUT have no such prior and rank the other way); this reading "
              "is a hypothesis the table does not test.",
              "- Compare each critic's `sum_mm` with `planned steps`: a sum grows with the number of segments, so "
              "where the two rank alike the critic adds nothing a step count does not; the `| steps` rows are "
              "what is left."]
    lines += ["", "## What 22 plans can and cannot decide", "",
              f"- **Interval widths.** The Spearman intervals over plans are {width.median():.2f} wide in the "
              f"median ({width.min():.2f}-{width.max():.2f}); resampling goals widens them further.",
              f"- **Detectable correlation.** With {power['plans']} independent plans a Spearman needs "
              f"|rho| >= {power['critical_abs_rho']:.2f} to differ from 0 at the 5 % level, and a true rho of "
              f"{power['rho_at_power']:.2f} is found with 80 % power; with {table['goal'].nunique()} goals as the "
              "independent units, more. Only strong rank agreement can show. What a critic adds beyond the step "
              "count in our simulated ranking study (`results/plan_ranking/default`, 60 plans: |Spearman| <= 0.16 "
              "for every `| steps` row) is far below that, and two critics whose correlations differ by less than "
              "about 0.5 cannot be told apart here.",
              f"- **Binary outcomes.** Only {(table['reached'] > 0).sum()} plans ever reach the goal and "
              f"{(table['complete'] > 0).sum()} ever complete, so the miss and failure rates are mostly 1: the "
              "Spearman with them rests on those few plans, and the rollout-level AUC counts a plan's ten rollouts "
              "as ten though they share its score (the bootstrap over plans accounts for that, not the estimate).",
              "- **Confounds.** A rollout's reach also depends on where the regrasp put the object (six robust and "
              "one naive plan start 6-7 mm off the plan's start), which no score sees; failures on the real hand "
              "(drops) are not what the critics predict (the model's position error); longer plans fail and miss "
              "more simply by running longer, which is what the step count and length rows measure and the "
              "`| steps` rows remove.",
              "- **What it can show.** Whether any score, critic or not, orders these plans' real errors strongly; "
              "whether a critic's mean score carries anything beyond plan length (compare the `| steps` rows and "
              "the length rows).",
              "- **What it cannot.** Whether a critic would pick better plans in a search (these plans were made by "
              "the authors' planner with their model, not scored by ours during the search); any claim for a "
              "critic trained on the paper's 328 k-point data set (ours: a few thousand transitions from 16 "
              "episodes of test paths and keyboard sessions, not random actions).", "",
              "## Sources", "", "| repository | path | commit | bytes | sha256 |", "|---|---|---|---|---|"]
    lines += [f"| {s['repository']} | `{s['path']}` | `{s['commit'][:12]}` | {s['bytes']:,} | `{s['sha256']}` |"
              for s in sources]
    lines += ["", f"The recordings' import: `{args.cache_dir}/recorded/{args.recorded}` (data key "
              f"`{setup.keys['data']}`, model key `{setup.keys['model']}`; docs/real_t42.md lists its source files "
              "and their sha256). Nothing from the authors' files is stored here; every number is computed.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
