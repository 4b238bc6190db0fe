"""The README's main job over root seeds 1-10 (scripts/quick_seeds.py): slow, run with `tox -e slow`."""

from __future__ import annotations

import importlib.util
import os

import pandas as pd
import pytest

from conftest import ROOT


def _script():
    spec = importlib.util.spec_from_file_location("quick_seeds", ROOT / "scripts" / "quick_seeds.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_seed_script_reads_seed_lists_and_judges_the_criteria():
    qs = _script()
    assert qs.seed_list("1-3,7,1000") == [1, 2, 3, 7, 1000]
    rows = [{"seed": s, "variant": v, "status": "ok", "plans": 2, "plans_solved": 2 if s < 9 or v == "A" else 1,
             "rollouts": 10, "rollouts_reached": int(s < 9 and v == "B"), "reached": s < 9 and v == "B"}
            for s in range(1, 11) for v in ("A", "B")]
    table = pd.DataFrame(rows)
    crit = qs.criteria(table)
    assert crit["solved_fraction"] == {"A": 1.0, "B": 0.9} and crit["seeds_reached"] == list(range(1, 9))
    assert crit["passes"]
    assert not qs.criteria(table, min_seeds=9)["passes"] and not qs.criteria(table, min_solved=0.95)["passes"]


@pytest.mark.slow
def test_the_quick_horseshoe_works_for_root_seeds_1_to_10(tmp_path):
    """Every variant solves >= 80 % of its plans over the ten seeds, and some variant reaches the goal (a rollout
    succeeds) in >= 8 of them; no seed's goal is cut off from the start. Uses $BENCH_CRITIC_CACHE where set."""
    qs = _script()
    cache = os.environ.get("BENCH_CRITIC_CACHE") or str(tmp_path / "cache")
    qs.main(["--seeds", "1-10", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
             "--cache-dir", cache])
    table = pd.read_csv(tmp_path / "out" / "quick_seeds.csv")
    assert (table["status"] == "ok").all(), table[table["status"] != "ok"]
    crit = qs.criteria(table)
    assert crit["passes"], (crit, table[["seed", "variant", "plans_solved", "rollouts_reached"]])
