from pathlib import Path

import pytest
import torch

from bench_critic.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def quick_scenario():
    """The shipped horseshoe scenario at its quick profile."""
    return load_scenario(SCENARIOS / "horseshoe.yaml", "quick")


@pytest.fixture(scope="session")
def tiny_scenario():
    """The shipped scenario shrunk to a few short episodes (the shipped file is what gets tested)."""
    return load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides={"data": {"episodes": 4, "max_steps": 60}})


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
