"""Every registered scenario kind ships a scenario, and a shrunken quick run of it completes with its report.

Each run reuses the session's quick data (the same hand, data settings and seed), so a kind costs its own
stages only; the shrink overrides below make each a few seconds to a minute on 2 cores.
"""

from __future__ import annotations

import pytest
import yaml

from bench_critic.evaluation.instrument import measure_scenario, write_instrument
from bench_critic.executors import SerialExecutor
from bench_critic.experiments import KINDS, get_kind
from bench_critic.scenario import load_scenario
from bench_critic.tracking.rundir import RunDir, read_manifest

from conftest import SCENARIOS

SMALL_CRITICS = {"samples": 600, "hyper_subsample": 100, "exact_gp_points": 100}
SHRINK = {
    "model_data_sweep": {"model_sweep": {"fractions": [0.5, 1.0], "seeds": 1, "horizons": [1, 5], "windows": 50}},
    "critic_data_sweep": {"critics": SMALL_CRITICS, "critic_sweep": {
        "fractions": [1.0], "seeds": 1, "critics": ["CRITIC"], "calibration": ["CRITIC", "MC-DROPOUT"],
        "k_values": [3, 5]}},
    "action_changes": {"critics": SMALL_CRITICS},
    "critic_map": {"critics": SMALL_CRITICS, "critic_map": {"critic": "CRITIC"}},
    "planning": {"critics": SMALL_CRITICS, "planning": {"variants": ["STANDARD", "CRITIC"], "seeds": 1,
                                                        "rollouts": 2, "planner": {"iterations": 300}}},
    # An open goal 5 mm towards the palm from the grasp: every plan solves, so every critic scores some.
    "plan_ranking": {"critics": SMALL_CRITICS, "ranking": {"critics": ["CRITIC", "MC-DROPOUT"]}, "planning": {
        "variants": ["STANDARD"], "seeds": 4, "rollouts": 3, "planner": {"iterations": 500},
        "goals": [{"center": [0.0, -95.0], "radius": 1.5, "success_radius": 4.0}]}},
}


def shipped_scenario(kind: str):
    for path in sorted(SCENARIOS.glob("*.yaml")):
        if (yaml.safe_load(path.read_text()) or {}).get("kind", "collect") == kind:
            return path
    return None


@pytest.mark.parametrize("kind", KINDS.names())
def test_every_registered_kind_runs_its_shipped_scenario(kind, quick_scenario, quick_cache, quick_data, tmp_path):
    path = shipped_scenario(kind) or (SCENARIOS / "horseshoe.yaml" if kind == "collect" else None)
    assert path is not None, f"the registered kind {kind!r} ships no scenario in {SCENARIOS}"
    shared = {"seed": quick_scenario.seed, "hand": quick_scenario.hand.model_dump(mode="json"),
              "data": quick_scenario.data.model_dump(mode="json")}
    overrides = {**shared, "kind": kind, **SHRINK.get(kind, {})}
    if kind == "collect":  # the horseshoe file, run as a collection: it may keep no planning section
        overrides["planning"] = None
    sc = load_scenario(path, "quick", overrides=overrides)
    run_dir = RunDir.create(sc, "test", tmp_path / "run")
    write_instrument(run_dir.path, measure_scenario(sc, quick_cache))  # as `bench-critic run` does first
    get_kind(kind).run(sc, run_dir, quick_cache, SerialExecutor())
    run_dir.complete()
    manifest = read_manifest(tmp_path / "run")
    assert manifest["status"] == "complete" and manifest["kind"] == kind
    report = next(p for p in (tmp_path / "run" / "report.md", tmp_path / "run" / "summary.md") if p.exists())
    text = report.read_text()
    assert len(text) > 200 and sc.name in text
    assert "instrument" in text.lower()
    if kind == "plan_ranking":  # every executed segment is scored by every ranking critic
        from bench_critic.tracking.schemas import EDGES
        from bench_critic.tracking.tables import read_table

        edges = read_table(tmp_path / "run" / EDGES.name, EDGES)
        assert set(edges["critic"]) == {"CRITIC", "MC-DROPOUT"} and (edges["actual_mm"] >= 0).all()
        assert "## Calibration on executed tree edges" in text
    # The report rebuilds from what the run stored, to the same text.
    get_kind(kind).report(tmp_path / "run")
    assert report.read_text() == text
