"""The README's main job over root seeds: does the quick horseshoe work for any seed, not just the shipped one?

    python scripts/quick_seeds.py --seeds 1-10 --runs /tmp/quick-seeds --out results/quick-seeds

runs ``bench-critic run scenarios/horseshoe.yaml --profile quick --set seed=N`` (through the CLI, so the goal's
check against the data runs as it does for a user) for each seed, one run at a time, each into ``RUNS/seed-N``
(an existing complete run there is read, not rerun), and writes ``quick_seeds.csv`` (one row per seed and variant:
plans solved, rollouts that reached the goal, success rate, the run's wall time and stage times) and
``quick_seeds.md`` (the table, the criteria below, the command, the git commit and the machine) under ``--out``.

The criteria (issue 21, item 7): every variant solves at least ``--min-solved`` (80 %) of its plans over all seeds,
and in at least ``--min-seeds`` (8) of them some variant *reaches the goal*: at least one of its rollouts succeeds.
A seed whose goal the run refuses as cut off from the start in the estimated workspace solves nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "horseshoe.yaml"
COLUMNS = ("seed", "variant", "status", "plans", "plans_solved", "rollouts", "rollouts_reached", "success_rate",
           "reached", "run_wall_s", "collect_s", "prepare_s", "plan_s", "run_dir")


def seed_list(text: str) -> list[int]:
    """``"1-10"`` or ``"1,7,1000"`` (or a mix) as a list of seeds."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


def _cli() -> list[str]:
    """The bench-critic command of this interpreter's environment."""
    exe = Path(sys.executable).with_name("bench-critic")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "bench_critic.cli"]


def run_seed(seed: int, run_dir: Path, sets: list[str], cache_dir: str | None, workers: int) -> tuple[str, float, str]:
    """Run the quick horseshoe at ``seed`` into ``run_dir`` (kept where it already completed): (status, wall s, why)."""
    manifest = run_dir / "manifest.json"
    if manifest.is_file() and json.loads(manifest.read_text()).get("status") == "complete":
        return "ok", float("nan"), ""
    if run_dir.exists():
        shutil.rmtree(run_dir)  # an unfinished run of an earlier try: start it again
    cmd = [*_cli(), "run", str(SCENARIO), "--profile", "quick", "--set", f"seed={seed}",
           *sum((["--set", s] for s in sets), []), "--out", str(run_dir), "--workers", str(workers), "--no-progress"]
    if cache_dir:
        cmd += ["--cache-dir", cache_dir]
    start = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = round(time.perf_counter() - start, 1)
    if res.returncode == 0:
        return "ok", wall, ""
    why = res.stderr.strip().splitlines()[-1] if res.stderr.strip() else f"exit code {res.returncode}"
    return ("goal cut off" if "cut off from the start" in why else "failed"), wall, why


def seed_rows(seed: int, run_dir: Path, status: str, wall: float, variants: list[str],
              plans_per_variant: int) -> list[dict]:
    """One row per variant of the seed's run (its ``plans_per_variant`` plans unsolved where it did not complete)."""
    if status != "ok":
        return [{"seed": seed, "variant": v, "status": status, "plans": plans_per_variant, "plans_solved": 0,
                 "rollouts": 0,
                 "rollouts_reached": 0, "success_rate": float("nan"), "reached": False, "run_wall_s": wall,
                 "collect_s": float("nan"), "prepare_s": float("nan"), "plan_s": float("nan"),
                 "run_dir": str(run_dir)} for v in variants]
    stages = json.loads((run_dir / "manifest.json").read_text()).get("stages", {})
    plans = pd.read_parquet(run_dir / "plans.parquet")
    rollouts = pd.read_parquet(run_dir / "rollouts.parquet")
    rows = []
    for v in variants:
        p, r = plans[plans["variant"] == v], rollouts[rollouts["variant"] == v]
        reached = int(r["success"].astype(bool).sum())
        rows.append({"seed": seed, "variant": v, "status": status, "plans": len(p),
                     "plans_solved": int((p["status"] == "solved").sum()), "rollouts": len(r),
                     "rollouts_reached": reached, "success_rate": reached / len(r) if len(r) else float("nan"),
                     "reached": reached > 0, "run_wall_s": wall, "collect_s": stages.get("collect", float("nan")),
                     "prepare_s": stages.get("prepare", float("nan")),
                     "plan_s": stages.get("plan_and_roll_out", float("nan")), "run_dir": str(run_dir)})
    return rows


def criteria(table: pd.DataFrame, min_solved: float = 0.8, min_seeds: int = 8) -> dict:
    """Per variant the fraction of plans solved over all seeds; the seeds in which some variant reached the goal;
    whether both criteria hold."""
    solved = {v: float(g["plans_solved"].sum() / max(1, g["plans"].sum())) for v, g in table.groupby("variant")}
    reached = sorted(int(s) for s, g in table.groupby("seed") if g["reached"].any())
    return {"solved_fraction": solved, "seeds_reached": reached, "seeds": int(table["seed"].nunique()),
            "passes": all(f >= min_solved for f in solved.values()) and len(reached) >= min_seeds,
            "min_solved": min_solved, "min_seeds": min_seeds}


def _markdown(table: pd.DataFrame, crit: dict, meta: dict) -> str:
    lines = [f"# The quick horseshoe over root seeds {meta['seeds']}", "",
             f"Command: `{meta['command']}`  ", f"Each run: `{meta['run_command']}`  ",
             f"Git commit: {meta['git']['commit']} (uncommitted changes: {meta['git']['dirty']})  ",
             f"Machine: {meta['machine']}  ", f"Date (UTC): {meta['date']}; total wall time {meta['wall_s']:.0f} s", "",
             "| seed | variant | status | plans solved | rollouts reached | success rate |",
             "| --- | --- | --- | --- | --- | --- |"]
    for row in table.itertuples():
        rate = "--" if pd.isna(row.success_rate) else f"{100 * row.success_rate:.0f} %"
        lines.append(f"| {row.seed} | {row.variant} | {row.status} | {row.plans_solved} / {row.plans} | "
                     f"{row.rollouts_reached} / {row.rollouts} | {rate} |")
    lines += ["", "| variant | plans solved (all seeds) | rollouts reached (all seeds) | seeds it reached the goal "
              "in |", "| --- | --- | --- | --- |"]
    for v, g in table.groupby("variant", sort=False):
        lines.append(f"| {v} | {int(g['plans_solved'].sum())} / {int(g['plans'].sum())} "
                     f"({100 * crit['solved_fraction'][v]:.0f} %) | {int(g['rollouts_reached'].sum())} / "
                     f"{int(g['rollouts'].sum())} | {int(g['reached'].sum())} of {g['seed'].nunique()} |")
    times = table.drop_duplicates("seed")
    which = ", ".join(map(str, crit["seeds_reached"])) or "none"
    lines += ["", f"Seeds in which some variant reached the goal (at least one rollout succeeded): "
              f"{len(crit['seeds_reached'])} of {crit['seeds']} ({which}).",
              f"Criteria: every variant solves >= {100 * crit['min_solved']:.0f} % of its plans, and some variant "
              f"reaches the goal in >= {crit['min_seeds']} seeds: **{'met' if crit['passes'] else 'not met'}**.", "",
              f"Time per run (s, median [min, max] over the seeds): whole run {_spread(times['run_wall_s'])}, "
              f"collection {_spread(times['collect_s'])}, models and critics {_spread(times['prepare_s'])}, "
              f"planning and rollouts {_spread(times['plan_s'])}.", "",
              f"What this does not show: {meta['plans']} plans and {meta['rollouts']} rollouts per variant and seed "
              "tell whether the main job works, not which variant is better (the default profile's twenty plans per variant are for that); "
              "times were measured on a machine shared with other jobs and vary with its load.", ""]
    return "\n".join(lines)


def _count(n: int) -> str:
    return {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 10: "ten"}.get(n, str(n))


def _spread(values: pd.Series) -> str:
    v = values.dropna()
    return "--" if v.empty else f"{v.median():.0f} [{v.min():.0f}, {v.max():.0f}]"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-10", help="root seeds: 1-10, or 1,7,1000 (default 1-10)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="more overrides for every run")
    ap.add_argument("--runs", default="runs/quick-seeds", help="where the run directories go (seed-N each)")
    ap.add_argument("--out", default="results/quick-seeds", help="where the CSV and the Markdown go")
    ap.add_argument("--cache-dir", default=None, help="the artifact cache (default: bench-critic's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--machine-note", default="", help="said after the machine, e.g. 'shared with other jobs'")
    ap.add_argument("--min-solved", type=float, default=0.8)
    ap.add_argument("--min-seeds", type=int, default=8)
    args = ap.parse_args(argv)

    from bench_critic.scenario import load_scenario
    from bench_critic.tracking.provenance import git_state, host_info

    cfg = load_scenario(SCENARIO, "quick", sets=args.set).planning
    variants = [v.name for v in cfg.variants]
    seeds = seed_list(args.seeds)
    start, rows = time.perf_counter(), []
    load_before = os.getloadavg()
    for seed in seeds:
        run_dir = Path(args.runs) / f"seed-{seed}"
        status, wall, why = run_seed(seed, run_dir, args.set, args.cache_dir, args.workers)
        rows += seed_rows(seed, run_dir, status, wall, variants, cfg.seeds * len(cfg.goals))
        got = {r["variant"]: f"{r['plans_solved']}/{r['plans']} solved, {r['rollouts_reached']}/{r['rollouts']} reached"
               for r in rows[-len(variants):]}
        print(f"seed {seed}: {status} in {wall} s {why} {got}", flush=True)
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    crit = criteria(table, args.min_solved, args.min_seeds)
    host = host_info()
    load = ", ".join(f"{a:.1f}" for a in (*load_before, *os.getloadavg()))
    machine = (f"{host['cpu']}, {host['cores']} cores ({host['os']}); load average (1, 5, 15 min) before and after "
               f"the runs: {load}{'; ' + args.machine_note if args.machine_note else ''}")
    sets = "".join(f" --set {s}" for s in args.set)
    meta = {"seeds": args.seeds, "plans": _count(cfg.seeds * len(cfg.goals)), "rollouts": _count(cfg.rollouts),
            "git": git_state(ROOT), "machine": machine,
            "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"), "wall_s": time.perf_counter() - start,
            "command": " ".join(["python scripts/quick_seeds.py", *(argv if argv is not None else sys.argv[1:])]),
            "run_command": f"bench-critic run scenarios/horseshoe.yaml --profile quick --set seed=N{sets} "
                           f"--workers {args.workers}"}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table.drop(columns=["run_dir"]).to_csv(out / "quick_seeds.csv", index=False)
    md = _markdown(table, crit, meta)
    (out / "quick_seeds.md").write_text(md)
    print(md)
    return 0 if crit["passes"] else 1


if __name__ == "__main__":
    sys.exit(main())
