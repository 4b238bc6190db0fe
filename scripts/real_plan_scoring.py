"""Critics on real plan rollouts (issue 24, item 5): do the critics rank the authors' ISRR plans by what they did?

    OMP_NUM_THREADS=1 python scripts/real_plan_scoring.py --cache-dir /tmp/rc \\
        --git-dir /work/.mirror/avishais+t42_autonomous_system/repo/.git \\
        --commit c5a5cc8dbf86691d9a88e6a696c5b8d51829e76f --out results/real-plan-scoring

trains the transition model and the critics on the imported real cyl35 recordings (``--recorded``, an import under
``<cache-dir>/recorded/``; docs/real_t42.md), reads the ISRR plans and their real rollouts from ``--commit`` of a
clone of ``avishais/t42_autonomous_system`` (a bare git directory is enough; files are extracted to a temporary
folder and read there), scores each plan along its segments with every critic, and writes under ``--out``:
``scores.csv`` (one row per plan: facts, outcomes, scores), ``ranking.csv`` (one row per scorer, outcome and
statistic, with its bootstrap interval over plans), ``clustered.csv`` (the same over goals), ``manifest.json``
(the set-up, the entries skipped, the cross-check with the authors' results files, the power analysis and each
source file's repository, path, commit and sha256; written last) and ``README.md``, which ``bench-critic report
DIR`` rebuilds from the others alone (``bench_critic/reports/real_plan_scoring.py``). Computation:
``bench_critic/real/plan_scoring.py``. No raw data are written.
"""

from __future__ import annotations

import argparse
import hashlib
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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
from bench_critic.reports.real_plan_scoring import rebuild
from bench_critic.reports.studies import write_study_manifest
from bench_critic.tracking.atomic import atomic_write_text

REPOSITORY = "avishais/t42_autonomous_system"
ISRR_DIR = "hand_control/plans/ISRR_submission"
RESULTS = ("hand_control/plans/results/naive.txt", "hand_control/plans/results/robust.txt")
SCENARIO, PROFILE = "scenarios/critic_data_sweep.yaml", "quick"
CRITIC_NAMES = ("CRITIC", "H-CRITIC", "H-CRITIC-R", "H-CRITIC-A", "EXACT-GP", "ENSEMBLE", "MC-DROPOUT")
SEED = 0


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


def cross_check(plans, theirs: dict) -> dict:
    """Our completion and goal-reach shares, counting frozen rollouts as the authors did, against theirs: the
    manifest's ``cross_check`` (``plans``, ``same``: how many equal, ``differ``: one line per plan that does not)."""
    same, differ = 0, []
    for p in plans:
        o = rollout_outcomes(p.executions, p.goal, max_frozen_share=1.1)
        ours = (100 * o["complete"].mean(), 100 * o["reached"].mean())
        t = theirs.get(p.name)
        if t is not None and all(abs(a - b) < 1e-9 for a, b in zip(ours, t, strict=True)):
            same += 1
        else:
            differ.append(f"{p.name} (ours {ours[0]:.0f} / {ours[1]:.0f} %, theirs {t})")
    return {"plans": len(plans), "same": same, "differ": differ}


def setup_facts(setup, sc) -> dict:
    """What the README says about the data each part trained on (counts only: the manifest's ``setup``)."""
    ds = setup.dataset.table
    return {"recorded_episodes": int(ds["episode"].nunique()), "recorded_steps": len(ds),
            "model_episodes": len(setup.model_episodes),
            "model_transitions": int(ds["episode"].isin(setup.model_episodes).sum()),
            "critic_episodes": len(setup.train_episodes),
            "critic_transitions": int(ds["episode"].isin(setup.train_episodes).sum()),
            "critic_samples": len(setup.train), "n_range": list(sc.critics.n_range),
            "n_history": sc.critics.n_history}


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

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "manifest.json").unlink(missing_ok=True)  # a previous run's: the tables below replace its own
    atomic_write_text(args.out / "scores.csv", table.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(args.out / "ranking.csv", ranking.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(args.out / "clustered.csv", clustered.to_csv(index=False, float_format="%.6g"))
    command = "OMP_NUM_THREADS=1 python scripts/real_plan_scoring.py " + shlex.join(
        sys.argv[1:] if argv is None else argv)
    # last: its presence marks the study complete, and with the tables it is all the report reads
    write_study_manifest(args.out, "real_plan_scoring", command, sources, started, scenario=SCENARIO,
                         profile=PROFILE, recorded=args.recorded, cache_dir=str(args.cache_dir),
                         samples=args.samples, resamples=args.resamples, seed=SEED, critics=list(CRITIC_NAMES),
                         setup=setup_facts(setup, sc), keys={k: setup.keys[k] for k in ("data", "model")},
                         skipped=skipped, cross_check=check, power=detectable_spearman(len(table)))
    rebuild(args.out)
    print(f"wrote {args.out} ({time.time() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
