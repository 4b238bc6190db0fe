import json

import numpy as np
import pandas as pd
import pytest

from bench_critic.data.episodes import COLUMNS, EpisodeTask, episode_table, run_episode
from bench_critic.data.policy import PolicyConfig, random_actions
from bench_critic.data.store import Collector, data_key, reusing, split_episodes, take_fraction
from bench_critic.executors import LocalExecutor, make_executor
from bench_critic.hand.hand import Failure
from bench_critic.tracking.atomic import atomic_write, atomic_write_json


def test_random_actions_are_piecewise_constant_bounded_and_seeded():
    cfg = PolicyConfig()
    a = random_actions(cfg, 20000, np.random.default_rng(0))
    assert a.shape == (20000, 2) and np.all(np.abs(a) <= 1)
    assert np.array_equal(a, random_actions(cfg, 20000, np.random.default_rng(0)))
    changes = np.flatnonzero(np.any(np.diff(a, axis=0) != 0, axis=1)) + 1
    holds = np.diff(np.r_[0, changes, len(a)])
    assert np.median(holds) >= cfg.hold_steps[0] and holds.max() <= cfg.long_hold_steps[1]
    segs = a[np.r_[0, changes]]
    same_sign = np.mean(np.sign(segs[:, 0]) == np.sign(segs[:, 1]))
    assert same_sign > 0.55  # biased toward both-close / both-open (uniform alone gives 0.5)


def test_episode_table_labels_the_failure_and_the_transitions_before_it():
    states = np.arange(6 * 4, dtype=float).reshape(6, 4)
    actions = np.zeros((5, 2))
    t = episode_table(3, states, actions, Failure.DROP, label_before=2)
    assert list(t.columns) == list(COLUMNS) and len(t) == 5
    assert t["fail_label"].tolist() == [False, False, True, True, True]
    assert t["failure"].astype(str).tolist() == ["none"] * 4 + ["drop"]
    assert np.array_equal(t[["next_x_mm", "next_y_mm"]].to_numpy(), states[1:, :2])
    ok = episode_table(3, states, actions, Failure.NONE, label_before=2)
    assert not ok["fail_label"].any()


def test_an_episode_depends_on_its_index_only(tiny_scenario):
    sc = tiny_scenario
    a = run_episode(EpisodeTask(sc.hand, sc.data, sc.seed, 2))
    b = run_episode(EpisodeTask(sc.hand, sc.data, sc.seed, 2))
    c = run_episode(EpisodeTask(sc.hand, sc.data, sc.seed, 3))
    pd.testing.assert_frame_equal(a, b)
    assert not a[["u_left", "u_right"]].head(5).equals(c[["u_left", "u_right"]].head(5))
    # consecutive rows chain: next state of one transition is the state of the next
    assert np.array_equal(a[["next_x_mm", "next_y_mm"]].to_numpy()[:-1], a[["x_mm", "y_mm"]].to_numpy()[1:])


def test_split_is_by_episode_disjoint_and_seeded():
    ids = np.arange(50)
    m, c = split_episodes(ids, 0.4, seed=1)
    assert len(m) == 20 and len(c) == 30
    assert set(m).isdisjoint(c) and set(m) | set(c) == set(ids)
    m2, _ = split_episodes(ids, 0.4, seed=1)
    m3, _ = split_episodes(ids, 0.4, seed=2)
    assert np.array_equal(m, m2) and not np.array_equal(m, m3)


def test_fractions_are_nested():
    ids = np.arange(100)
    small, large = take_fraction(ids, 0.1, 0, "model"), take_fraction(ids, 0.5, 0, "model")
    assert len(small) == 10 and len(large) == 50 and set(small) <= set(large)
    with pytest.raises(ValueError):
        take_fraction(ids, 0.0, 0, "model")


def test_collection_is_identical_with_one_or_two_workers(tiny_scenario, tmp_path):
    serial = Collector(tiny_scenario, tmp_path / "a").collect()
    pool = LocalExecutor(2)
    try:
        parallel = Collector(tiny_scenario, tmp_path / "b", pool).collect()
    finally:
        pool.close()
    pd.testing.assert_frame_equal(serial.table, parallel.table)
    assert serial.table["episode"].nunique() == tiny_scenario.data.episodes
    assert serial.meta["sha256"] == parallel.meta["sha256"]


def test_a_run_reads_its_dataset_once(tiny_scenario, tmp_path, monkeypatch):
    """Inside ``reusing(dataset)`` (a run's stages, after its collection) a collector of the same key takes the
    dataset in hand: no file is read, even where the files are gone; another key, or outside the block, reads."""
    import bench_critic.data.store as store

    first = Collector(tiny_scenario, tmp_path).collect()
    reads = []
    monkeypatch.setattr(store, "read_checked_table", lambda path: reads.append(path) or pq_read(path))
    table_path, meta_path = Collector(tiny_scenario, tmp_path).dataset_paths()
    with reusing(first):
        table_path.rename(table_path.with_suffix(".moved"))
        inside = Collector(tiny_scenario, tmp_path)
        got = inside.collect()
        assert got.table is first.table and got.meta == first.meta and inside.stats["episodes_run"] == 0
        assert reads == []
        other = tiny_scenario.model_copy(update={"seed": tiny_scenario.seed + 1})
        assert Collector(other, tmp_path).load_complete() is None  # another key: its own (absent) files
    table_path.with_suffix(".moved").rename(table_path)
    after = Collector(tiny_scenario, tmp_path).load_complete()
    assert reads == [table_path] and after.table.equals(first.table) and after.table is not first.table


def pq_read(path):
    import pyarrow.parquet as pq

    return pq.read_table(path)


def test_collection_resumes_and_rebuilds_corrupt_files(tiny_scenario, tmp_path):
    col = Collector(tiny_scenario, tmp_path)
    first = col.collect()
    assert col.stats["episodes_run"] == tiny_scenario.data.episodes
    # complete: loaded, nothing re-run
    again = Collector(tiny_scenario, tmp_path)
    pd.testing.assert_frame_equal(again.collect().table, first.table)
    assert again.stats["episodes_run"] == 0
    # an interrupted run: the consolidated table is gone, one episode file truncated, one missing
    table_path, meta_path = col.dataset_paths()
    meta_path.unlink()
    ep1 = col.episode_path(1)
    ep1.write_bytes(ep1.read_bytes()[:100])
    col.episode_path(2).unlink()
    resumed = Collector(tiny_scenario, tmp_path)
    pd.testing.assert_frame_equal(resumed.collect().table, first.table)
    assert resumed.stats["episodes_run"] == 2
    # a corrupted consolidated table fails its checksum and is rebuilt from the episode files
    table_path.write_bytes(b"garbage")
    rebuilt = Collector(tiny_scenario, tmp_path)
    pd.testing.assert_frame_equal(rebuilt.collect().table, first.table)
    assert rebuilt.stats["episodes_run"] == 0
    # bytes changed inside an episode file (same size, still a parquet file): its page checksum fails
    meta_path.unlink()
    ep0 = col.episode_path(0)
    raw = bytearray(ep0.read_bytes())
    for i in range(40, 200, 7):
        raw[i] ^= 0xFF
    ep0.write_bytes(bytes(raw))
    again = Collector(tiny_scenario, tmp_path)
    pd.testing.assert_frame_equal(again.collect().table, first.table)
    assert again.stats["episodes_run"] == 1
    # a writer killed mid-file leaves a temporary that the next collection removes
    stale = col.dir / ".ep_000009.parquet.abc.tmp"
    stale.write_bytes(b"partial")
    meta_path.unlink()
    Collector(tiny_scenario, tmp_path).collect()
    assert not stale.exists()


def test_atomic_write_leaves_the_target_untouched_when_the_writer_fails(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_json(target, {"v": 1})

    def broken(path):
        path.write_text("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(target, broken)
    assert json.loads(target.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_a_larger_profile_reuses_the_episodes_of_a_smaller_one(tiny_scenario, tmp_path):
    small = Collector(tiny_scenario, tmp_path).collect()
    bigger = tiny_scenario.model_copy(update={"data": tiny_scenario.data.model_copy(update={"episodes": 6})})
    assert data_key(bigger) == data_key(tiny_scenario)
    col = Collector(bigger, tmp_path)
    big = col.collect()
    assert col.stats["episodes_run"] == 2
    pd.testing.assert_frame_equal(big.subset(small.episode_ids).table, small.table)


def test_the_cache_key_follows_what_determines_the_data(tiny_scenario):
    other_seed = tiny_scenario.model_copy(update={"seed": tiny_scenario.seed + 1})
    hand = tiny_scenario.hand.model_copy(update={"grasp": tiny_scenario.hand.grasp.model_copy(
        update={"grasp_load_n": 5.0})})
    labels = tiny_scenario.data.model_copy(update={"failure_label_before": 5})
    count = tiny_scenario.data.model_copy(update={"episodes": 99})
    keys = {data_key(tiny_scenario), data_key(other_seed), data_key(tiny_scenario.model_copy(update={"hand": hand})),
            data_key(tiny_scenario.model_copy(update={"data": labels}))}
    assert len(keys) == 4
    assert data_key(tiny_scenario.model_copy(update={"data": count})) == data_key(tiny_scenario)


def test_unknown_executor_is_refused():
    with pytest.raises(ValueError, match="expected one of local, ray"):
        make_executor("slurm", 2)
