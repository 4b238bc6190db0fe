import pandas as pd
import pytest

from bench_critic.data.store import Collector

ray = pytest.importorskip("ray", reason="the Ray executor is an optional extra")
pytestmark = pytest.mark.ray


def test_ray_executor_gives_the_same_dataset_as_the_local_one(tiny_scenario, tmp_path):
    from bench_critic.executors import RayExecutor

    local = Collector(tiny_scenario, tmp_path / "local").collect()
    executor = RayExecutor(2)
    try:
        distributed = Collector(tiny_scenario, tmp_path / "ray", executor).collect()
    finally:
        executor.close()
    pd.testing.assert_frame_equal(local.table, distributed.table)
