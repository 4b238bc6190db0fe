"""The paper's own numbers, re-analysed (issue 23, item 1): its per-plan results from the authors' repository.

    python scripts/paper_anchor.py --git-dir /work/.mirror/andrewkimmel+beliefspaceplanning/repo \\
        --commit 52ca4920b9682394e3ce7786fa0075a9fe4d6ddd --out results/paper

reads, from a clone (a bare git directory is enough) of github.com/andrewkimmel/beliefspaceplanning at
``--commit``, the result files of the Fig. 4 horseshoe (``rollout_node/set/set14c_7``) and of Table I
(``rollout_node/set/set19c_7/results``), one line per plan, and writes under ``--out``: ``anchor.csv`` (one row
per plan), ``manifest.json`` (the command, the seed, the check of the merged file and, under ``sources``, the
repository, path, commit and sha256 of each file read; written last) and ``README.md`` (the analysis of
bench_critic/reports/paper_anchor.py: per arm, per comparison, the verdicts and what the data cannot decide),
which ``bench-critic report DIR`` rebuilds from the first two alone. Only these per-plan numbers are carried over;
the repository has no licence, no code is copied.
"""

from __future__ import annotations

import argparse
import hashlib
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from bench_critic.reports.paper_anchor import parse_results
from bench_critic.reports.paper_anchor_report import ANCHOR_COLUMNS, REPOSITORY, rebuild
from bench_critic.reports.studies import write_study_manifest
from bench_critic.tracking.atomic import atomic_write

SET_DIR = "rollout_node/set"
# (set, arm, file under SET_DIR): the paper's arm names for the authors' planner modes.
SOURCES = (("set14c_7", "STANDARD", "set14c_7/naive_goal.txt"),
           ("set14c_7", "CRITIC", "set14c_7/naive_withCriticCost_noHistory.txt"),
           ("set14c_7", "H-CRITIC", "set14c_7/naive_withCriticCost_withCriticSeq.txt"),
           ("set19c_7", "STANDARD", "set19c_7/results/naive_goal.txt"),
           ("set19c_7", "H-CRITIC", "set19c_7/results/naive_withCriticCost.txt"))
# Table I's figures in set19c_7/results/inPaper by arm, and the prefix of that arm's plan names before "_goal":
# the plan each figure shows is the one whose results/ figure is the same blob.
IN_PAPER = {"STANDARD": ("naive_goal{k}.png", "naive"),
            "H-CRITIC": ("naive_withCriticCost_goal{k}.png", "naive_withCriticCost_withCriticSeq")}
# A set14c_7 file that should only repeat the CRITIC and H-CRITIC lines: checked, not analysed.
UNION = "set14c_7/naive_withCriticCost.txt"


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
    df = pd.DataFrame(rows, columns=list(ANCHOR_COLUMNS))
    df["table_i_goal"] = pd.array([r["table_i_goal"] for r in rows], dtype="Int64")
    return df, sources


def union_check(git_dir: Path, commit: str, df: pd.DataFrame, sources: list[dict]) -> dict:
    """Whether ``UNION`` holds exactly the horseshoe's CRITIC and H-CRITIC plans (the manifest's ``union_check``:
    ``file``, ``holds_exactly``, ``plans`` expected, ``lines`` read); records the file in ``sources``."""
    path = f"{SET_DIR}/{UNION}"
    data = git(git_dir, "show", f"{commit}:{path}")
    sources.append({"repository": REPOSITORY, "path": path, "commit": commit, "set": "set14c_7", "arm": None,
                    "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
                    "note": "checked to repeat the CRITIC and H-CRITIC files; not analysed"})
    got = {(p.name, p.not_failed_pct, p.reached_pct) for p in parse_results(data.decode("utf-8"), path)}
    h = df[(df["set"] == "set14c_7") & df["arm"].isin(["CRITIC", "H-CRITIC"])]
    want = set(zip(h["paper_name"], h["not_failed_pct"], h["reached_pct"], strict=True))
    return {"file": UNION, "holds_exactly": got == want, "plans": len(want), "lines": len(got)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--git-dir", type=Path, required=True, help="a clone of andrewkimmel/beliefspaceplanning")
    ap.add_argument("--commit", required=True, help="the commit to read (a full sha is recorded)")
    ap.add_argument("--out", type=Path, default=Path("results/paper"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    started = time.time()
    commit = git(args.git_dir, "rev-parse", "--verify", f"{args.commit}^{{commit}}").decode().strip()
    df, sources = read_sources(args.git_dir, commit)
    command = "python scripts/paper_anchor.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    union = union_check(args.git_dir, commit, df, sources)
    (args.out / "manifest.json").unlink(missing_ok=True)  # a previous run's: anchor.csv below replaces its own
    atomic_write(args.out / "anchor.csv", lambda p: df.to_csv(p, index=False))
    # last: its presence marks the study complete, and with anchor.csv it is all the report reads
    write_study_manifest(args.out, "paper_anchor", command, sources, started, repository=REPOSITORY,
                         repository_commit=commit, seed=args.seed, union_check=union)
    rebuild(args.out)
    print(f"wrote {len(df)} plans from {len(sources)} files to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
