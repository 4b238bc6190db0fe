"""The inspection commands answer at once: ``list``, ``validate``, ``--help`` and ``--version``, each run in a fresh
interpreter, import none of the learning, physics, cluster or planning libraries (the registries describe their
components by reference), and no command prints a third party's banner."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from bench_critic.critics.registry import CRITICS
from bench_critic.experiments import KINDS
from bench_critic.registry import Lazy

from conftest import ROOT

HEAVY = ("torch", "gpytorch", "pybullet", "ray", "ompl")
# Allowed in principle, but each costs a large share of the 1.5 s these commands may take: kept out as well.
SLOW = ("pandas", "pyarrow", "scipy", "matplotlib", "rerun")

PROBE = """
import json, sys
from bench_critic.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exit:  # --help and --version leave through argparse
    code = exit.code
print(json.dumps({"code": code, "modules": sorted({m.split(".")[0] for m in sys.modules})}))
"""


def run_python(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "BENCH_CRITIC_PLUGINS"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize("args", [["list"], ["validate", "scenarios/horseshoe.yaml"], ["--help"], ["--version"]],
                         ids=lambda a: " ".join(a))
def test_an_inspection_command_imports_no_heavy_library(args):
    res = run_python("-c", PROBE, *args)
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["code"] == 0, res.stderr
    assert [m for m in (*HEAVY, *SLOW) if m in report["modules"]] == []
    assert "pybullet build time" not in res.stdout + res.stderr


def test_importing_the_hand_prints_no_pybullet_banner():
    res = run_python("-c", "import bench_critic.hand.hand, pybullet; print('ok')")
    assert res.returncode == 0, res.stderr
    assert res.stdout == "ok\n" and "pybullet" not in res.stderr


def test_the_built_in_critics_and_kinds_are_registered_by_reference():
    """Their entries name the modules their code lives in (imported when first used), with summaries."""
    built_in = [e for e in CRITICS.entries() if e.module.startswith("bench_critic.")]
    assert built_in and all(isinstance(e.target, Lazy) and e.summary for e in built_in)
    assert {e.module for e in built_in} == {"bench_critic.critics.local_gp", "bench_critic.critics.exact_gp",
                                            "bench_critic.critics.baselines", "bench_critic.critics.authors_gp"}
    for entry in KINDS.entries():
        assert isinstance(entry.obj.run, Lazy) and isinstance(entry.obj.report, Lazy) and entry.summary
        assert entry.obj.run.module.startswith("bench_critic.experiments.")
