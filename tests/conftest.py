import statistics
import time
from pathlib import Path

import pytest
import torch

from bench_critic.config_base import deep_merge
from bench_critic.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

# The quick horseshoe as the suite runs it: the data, planning budget and classifier threshold at which every margin
# of the suite's trained-model tests was measured (64 episodes, two plans per variant of 1,500 iterations, failure
# threshold 0.5). The shipped quick profile -- the README's main job -- is sized to work for any root seed instead
# (results/quick-seeds/: twice the data, 4,000 iterations, three plans, threshold 0.8); the suite pins its own sizes
# so that neither its run time nor its measured margins move with the main job's.
SUITE_QUICK = {"data": {"episodes": 64},
               "planning": {"seeds": 2, "failure_threshold": 0.5, "planner": {"iterations": 1500}}}
SUITE_QUICK_SETS = ["data.episodes=64", "planning.seeds=2", "planning.failure_threshold=0.5",
                    "planning.planner.iterations=1500"]


def median_seconds(fn, repeats: int) -> float:
    """The median wall time of ``repeats`` calls of ``fn`` (benchmarks that report a ratio measured in one run)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def suite_quick(overrides: dict | None = None, **kwargs):
    """The shipped horseshoe at its quick profile with the suite's sizes (``SUITE_QUICK``) and ``overrides``."""
    return load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides=deep_merge(SUITE_QUICK, overrides or {}),
                         **kwargs)


def suite_quick_args() -> list[str]:
    """``SUITE_QUICK`` as the command line's ``--set`` arguments."""
    return [arg for s in SUITE_QUICK_SETS for arg in ("--set", s)]


@pytest.fixture(scope="session")
def quick_scenario():
    """The shipped horseshoe scenario at its quick profile, with the suite's sizes."""
    return suite_quick()


@pytest.fixture(scope="session")
def tiny_scenario():
    """The shipped scenario shrunk to a few short episodes (the shipped file is what gets tested)."""
    return suite_quick({"data": {"episodes": 4, "max_steps": 60}})


@pytest.fixture(scope="session")
def quick_cache(tmp_path_factory):
    """The artifact cache the quick profile's data are collected into once per session."""
    return tmp_path_factory.mktemp("quick-cache")


@pytest.fixture(scope="session")
def quick_data(quick_scenario, quick_cache):
    """The quick profile's dataset (collected once per session) with its key and episode split."""
    from bench_critic.data.store import Collector, data_key, split_episodes
    from bench_critic.executors import LocalExecutor

    pool = LocalExecutor(2)
    try:
        ds = Collector(quick_scenario, quick_cache, pool).collect()
    finally:
        pool.close()
    model_eps, held_out = split_episodes(ds.episode_ids, quick_scenario.data.split.model_fraction,
                                         quick_scenario.seed)
    return ds, data_key(quick_scenario), model_eps, held_out


@pytest.fixture(scope="session")
def quick_model(quick_data, tmp_path_factory):
    """The single transition model trained on the quick profile's H_model episodes."""
    from bench_critic.models.config import ModelsConfig
    from bench_critic.models.fitting import transition_model

    ds, key, model_eps, _ = quick_data
    return transition_model(ds, key, model_eps, ModelsConfig(), 0, "single", tmp_path_factory.mktemp("models"))


@pytest.fixture(scope="module")
def one_torch_thread():
    """Run a module with one torch thread (small GPs and benchmarks), restoring the setting after."""
    # Small GPs are dominated by thread start-up; on a shared 2-core machine two threads are far slower than one.
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def run_in_pool(sc, path, cache, workers: int = 2):
    """Run scenario ``sc``'s kind into a new run directory at ``path`` on a pool of ``workers`` processes."""
    from bench_critic.executors import LocalExecutor
    from bench_critic.experiments import get_kind
    from bench_critic.tracking.rundir import RunDir

    run_dir = RunDir.create(sc, "test", path)
    pool = LocalExecutor(workers)
    try:
        get_kind(sc.kind).run(sc, run_dir, cache, pool)
    finally:
        pool.close()
    return path
