"""Kind ``collect``: the random-action data of a scenario, its summary and workspace picture."""

from __future__ import annotations

import json
from pathlib import Path

from bench_critic.data.store import Collector
from bench_critic.evaluation.instrument import read_instrument
from bench_critic.executors import Executor
from bench_critic.scenario import Scenario
from bench_critic.tracking.rundir import RunDir, read_manifest


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> None:
    """Collect (or load) the dataset, store its arcs beside the run, and write the report (with the
    instrument measurements `bench-critic run` stores before every kind)."""
    with run_dir.stage("collect"):
        collector = Collector(sc, cache_root, executor, progress)
        collector.collect()
    run_dir.record(cache_keys={"data": collector.key}, collection=collector.stats,
                   dataset=str(collector.dataset_paths()[0]))
    report(run_dir.path)


def report(run_dir: str | Path) -> str:
    """Rebuild summary.md and workspace.png from the cached dataset the manifest names."""
    from bench_critic.reports.collection import write_collection_report

    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    table_path = Path(manifest["dataset"])
    from bench_critic.data.store import Dataset, read_checked_table

    meta = json.loads(table_path.with_suffix(".json").read_text())
    dataset = Dataset(read_checked_table(table_path).to_pandas(), meta)
    arcs = read_checked_table(table_path.parent / "arcs.parquet").to_pandas()
    return write_collection_report(dataset, arcs, manifest.get("collection", {}), run_dir, manifest["command"],
                                   scenario=manifest["scenario"], seed=manifest["seed"],
                                   instrument=read_instrument(run_dir))
