"""The figures of a saved ``tox -e bench`` run, as the Markdown table the README's speed section quotes.

``python -m bench_critic.bench_table [FILE.json]`` prints, for each benchmark of a pytest-benchmark JSON (default:
the newest under ``results/bench/``), its median and the figures it recorded in ``extra_info`` (rates, ratios), and
the machine and commit it ran on.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

STORAGE = Path("results/bench")


def newest(storage: Path = STORAGE) -> Path:
    """The most recently saved benchmark run under ``storage`` (files are numbered in saving order)."""
    runs = sorted(storage.glob("*/*.json"), key=lambda p: (p.name.split("_", 1)[0], p.parent.name))
    if not runs:
        raise FileNotFoundError(f"{storage}: no saved benchmark run (run `tox -e bench`)")
    return runs[-1]


def table(path: Path) -> str:
    """The Markdown table of one saved run."""
    try:
        data = json.loads(path.read_text())
        machine, commit = data["machine_info"], data.get("commit_info", {})
        benchmarks = data["benchmarks"]
    except (OSError, ValueError, KeyError) as err:
        raise ValueError(f"{path}: not a pytest-benchmark JSON file ({err})") from None
    lines = [f"{path}: {machine.get('cpu', {}).get('brand_raw', machine.get('processor', '?'))}, "
             f"{machine.get('cpu', {}).get('count', '?')} CPUs, Python {machine.get('python_version', '?')}, "
             f"git {str(commit.get('id', '?'))[:12]}{' (dirty)' if commit.get('dirty') else ''}, "
             f"{data.get('datetime', '?')}", "",
             "| benchmark | median (s) | rounds | recorded figures |", "| --- | --- | --- | --- |"]
    for b in benchmarks:
        extra = ", ".join(f"{k} {v}" for k, v in sorted(b.get("extra_info", {}).items()))
        lines.append(f"| {b['name']} | {b['stats']['median']:.4g} | {b['stats']['rounds']} | {extra} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        print(table(Path(argv[0]) if argv else newest()))
    except (FileNotFoundError, ValueError) as err:
        print(f"bench_table: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
