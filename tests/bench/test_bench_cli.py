"""Latency of the inspection commands (``tox -e bench``): ``--version``, ``--help``, ``list`` and ``validate`` each
timed as the user runs them, a fresh ``bench-critic`` process from start to exit. Figures go to the README (issue
21 asks for at most 1.5 s each on 2 cores), never into asserts: a shared machine's load moves them."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COMMANDS = {"--version": ["--version"], "--help": ["--help"], "list": ["list"],
            "validate": ["validate", "scenarios/horseshoe.yaml"]}
ROUNDS = 5

pytestmark = pytest.mark.benchmark


def _command() -> list[str]:
    exe = Path(sys.executable).with_name("bench-critic")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "bench_critic.cli"]


@pytest.mark.parametrize("name", list(COMMANDS))
def test_cli_command_seconds(benchmark, name):
    env = {k: v for k, v in os.environ.items() if k != "BENCH_CRITIC_PLUGINS"}
    cmd = [*_command(), *COMMANDS[name]]

    def run():
        res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, timeout=120)
        assert res.returncode == 0, res.stderr  # a command that fails is not timed
        return res

    benchmark.pedantic(run, rounds=ROUNDS, iterations=1, warmup_rounds=1)
    median = benchmark.stats.stats.median
    benchmark.extra_info.update(command=" ".join(["bench-critic", *COMMANDS[name]]), median_s=round(median, 3),
                                cpus=os.cpu_count())
    print(f"\nbench-critic {' '.join(COMMANDS[name]):34s} median {median:.2f} s over {ROUNDS} runs "
          f"(min {benchmark.stats.stats.min:.2f} s)")
