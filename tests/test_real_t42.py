from __future__ import annotations

import argparse
import json
import os
import pickle

import numpy as np
import pandas as pd
import pytest

from bench_critic.data.episodes import COLUMNS, FAILURE_KINDS
from bench_critic.evaluation.instrument import smoothness, workspace_extent
from bench_critic.real.t42 import (
    ACTION_SCALE,
    LOAD_SCALE,
    RecordingError,
    add_import_parser,
    import_t42,
    load_recorded,
)
from bench_critic.real.unpickle import RefusedPickle, UnreadablePickle, load_restricted
from bench_critic.tracking.atomic import sha256_file


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def make_states(n: int, angle0: float = 0.5, angle_rate: float = 0.0, load1: float = 100.0,
                load2: float = -50.0) -> np.ndarray:
    """(n, 13) rows as the recorder writes them: the camera delivers a frame at rows 4k and 4k + 3 only,
    the rows between repeat the last frame; x, y in mm, markers in metres, loads of opposite signs."""
    s = np.zeros((n, 13))
    for r in range(n):
        src = r if r % 4 in (0, 3) else r - r % 4
        s[r, 0], s[r, 1] = 10 + 0.1 * src, 50 + 0.05 * src
    s[:, 2] = _wrap(angle0 + angle_rate * np.arange(n))
    s[:, 3:11] = 0.01 * np.arange(1, 9)
    s[:, 11], s[:, 12] = load1, load2
    return s


def actions(n: int, switch: int = 20) -> np.ndarray:
    a = np.tile([-1.0, 1.0], (n, 1))
    a[switch:] = [1.5, 0.0]
    return a


def dropped_states() -> np.ndarray:
    """41 live rows, then the camera's last frame (row 40) repeated for 9 more rows."""
    s = make_states(50)
    s[41:, :11] = s[40, :11]
    s[45:, 11], s[45:, 12] = 5.0, -2.0
    return s


def dump(path, obj, protocol: int = 2):
    path.write_bytes(pickle.dumps(obj, protocol=protocol))
    return path


def write_testpaths(tmp_path, name="testpaths_cyl35_d_v0.pkl", protocol=2):
    s0 = make_states(40)
    s0[5, 12] = 0.0  # a load dropout
    s0[:4, 3] = 1.0864  # marker 0 lost: its placeholder
    s1 = make_states(40, angle0=3.0, angle_rate=0.02)  # crosses +pi at row 8
    obj = [[actions(41), actions(41), actions(60)], [s0, s1, dropped_states()], "cyl35", [True, True, False]]
    return dump(tmp_path / name, obj, protocol)


def manual(tmp_path, k: int, states: np.ndarray):
    return dump(tmp_path / f"manual_path_cyl35_{k}.pkl", [states, actions(len(states))])


class Evil:
    def __init__(self, func, arg):
        self.func, self.arg = func, arg

    def __reduce__(self):
        return self.func, (self.arg,)


@pytest.mark.parametrize("how", ["os.system", "builtins.eval"])
def test_a_hostile_pickle_is_refused_naming_the_file_and_the_global_and_nothing_runs(tmp_path, how):
    marker = tmp_path / "ran"
    evil = (Evil(os.system, f"touch {marker}") if how == "os.system"
            else Evil(eval, f"open({str(marker)!r}, 'w').close()"))
    bad = dump(tmp_path / "testpaths_evil.pkl", [[evil], [make_states(8)], "x", [True]])
    good = write_testpaths(tmp_path)
    out = tmp_path / "store"
    with pytest.raises(RefusedPickle) as err:
        import_t42([good, bad], "evil", out)
    expected = f"{os.system.__module__}.system" if how == "os.system" else "builtins.eval"
    assert str(bad) in str(err.value) and expected in str(err.value)
    assert not marker.exists()
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_an_object_array_and_an_ndarray_subclass_are_refused(tmp_path):
    objects = dump(tmp_path / "o.pkl", [np.array([1, "a"], dtype=object)])
    with pytest.raises(RefusedPickle, match="dtype"):
        load_restricted(objects)
    masked = dump(tmp_path / "m.pkl", [np.ma.masked_array([1.0, 2.0], mask=[0, 1])])
    with pytest.raises(RefusedPickle, match=r"numpy\.ma"):
        load_restricted(masked)


def test_a_file_over_the_size_limit_or_not_a_pickle_is_unreadable_naming_the_file(tmp_path):
    path = write_testpaths(tmp_path)
    with pytest.raises(UnreadablePickle, match="limit") as err:
        import_t42([path], "big", tmp_path / "store", max_bytes=100)
    assert str(path) in str(err.value)
    cut = tmp_path / "cut.pkl"
    cut.write_bytes(path.read_bytes()[:200])
    with pytest.raises(UnreadablePickle, match="not a readable pickle"):
        load_restricted(cut)
    assert not (tmp_path / "store").exists()


@pytest.mark.parametrize("protocol", [0, 2])
def test_python2_style_pickles_read_back_their_arrays(tmp_path, protocol):
    obj = load_restricted(write_testpaths(tmp_path, protocol=protocol))
    assert obj[2] == "cyl35" and obj[3] == [True, True, False]
    np.testing.assert_array_equal(obj[1][1], make_states(40, angle0=3.0, angle_rate=0.02))


def test_steps_are_four_rows_averaging_fresh_camera_readings_with_loads_scaled_and_signed(tmp_path):
    s = import_t42([write_testpaths(tmp_path)], "t", tmp_path / "store")
    ds = load_recorded(tmp_path / "store")
    ep = ds.table[ds.table.episode == 0]
    assert len(ep) == 9  # 40 rows = 10 steps
    k = np.arange(9)
    # the fresh readings of step k are rows 4k and 4k + 3; the repeated rows between them do not count
    np.testing.assert_allclose(ep.x_mm, 10 + 0.4 * k + 0.15)
    np.testing.assert_allclose(ep.y_mm, 50 + 0.2 * k + 0.075)
    np.testing.assert_allclose(ep.next_x_mm, 10 + 0.4 * (k + 1) + 0.15)
    # both loads positive when pulling; the zero reading at row 5 is a dropout, not averaged
    np.testing.assert_allclose(ep.load_left_n, 100 * LOAD_SCALE)
    np.testing.assert_allclose(ep.load_right_n, 50 * LOAD_SCALE)
    np.testing.assert_allclose(ep[["u_left", "u_right"]].to_numpy()[:5], [[-ACTION_SCALE, ACTION_SCALE]] * 5)
    np.testing.assert_allclose(ep[["u_left", "u_right"]].to_numpy()[5:], [[1.0, 0.0]] * 4)
    assert (ep.failure.astype(str) == "none").all() and not ep.fail_label.any()
    info = s["per_episode"][0]
    assert info["repeated_rows"] == 20 and info["zero_load_readings"] == 1 and info["label_source"] == "flag"


def test_a_dropped_episode_is_a_failure_with_its_frozen_tail_cut(tmp_path):
    s = import_t42([write_testpaths(tmp_path)], "t", tmp_path / "store")
    ep = load_recorded(tmp_path / "store").table.query("episode == 2")
    # 41 rows remain (the first frozen row is the last observation): 11 steps, 10 transitions
    assert len(ep) == 10 and s["per_episode"][2]["trimmed_rows"] == 9
    assert ep.next_x_mm.iloc[-1] == pytest.approx(14.0)
    assert list(ep.failure.astype(str)) == ["none"] * 9 + ["drop"]
    assert list(ep.fail_label) == [False] * 7 + [True] * 3
    assert s["episode_end"] == {"none": 2, "drop": 1}


def test_the_angle_is_unwrapped_and_lost_markers_are_missing(tmp_path):
    import_t42([write_testpaths(tmp_path)], "t", tmp_path / "store")
    steps = pd.read_parquet(tmp_path / "store" / "steps.parquet")
    angle = steps.query("episode == 1").angle_rad.to_numpy()
    assert np.all(np.diff(angle) > 0) and angle.max() > np.pi
    np.testing.assert_allclose(angle, 3.0 + 0.02 * (4 * np.arange(10) + 1.5))
    first = steps.query("episode == 0")
    assert np.isnan(first.marker0_x_mm.iloc[0]) and first.marker0_x_mm.iloc[1] == pytest.approx(10.0)
    assert first.marker3_y_mm.iloc[0] == pytest.approx(80.0)


def test_manual_paths_have_inferred_endings(tmp_path):
    overload = make_states(40)
    overload[-2:, 11] = 300.0
    files = [manual(tmp_path, 0, make_states(40)), manual(tmp_path, 1, dropped_states()), manual(tmp_path, 2, overload)]
    s = import_t42(files, "m", tmp_path / "store")
    assert [e["failure"] for e in s["per_episode"]] == ["none", "drop", "overload"]
    assert {e["label_source"] for e in s["per_episode"]} == {"inferred"}
    assert [e["trimmed_rows"] for e in s["per_episode"]] == [0, 9, 0]


def test_the_store_holds_our_tables_and_the_instrument_reads_them(tmp_path):
    out = tmp_path / "store"
    import_t42([write_testpaths(tmp_path), manual(tmp_path, 0, make_states(40))], "t", out)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["arcs.parquet", "dataset-4.json", "dataset-4.parquet", *[f"ep_00000{i}.parquet" for i in range(4)],
                     "steps.parquet"]
    ds = load_recorded(out)
    t = ds.table
    assert list(t.columns) == list(COLUMNS)
    assert t.episode.dtype == np.int32 and t.step.dtype == np.int32 and t.fail_label.dtype == bool
    assert all(t[c].dtype == np.float64 for c in COLUMNS[2:-2])
    assert list(t.failure.cat.categories) == list(FAILURE_KINDS)
    assert ds.meta["sha256"] == sha256_file(out / "dataset-4.parquet") and ds.meta["episodes"] == 4
    ep = pd.read_parquet(out / "ep_000002.parquet")
    pd.testing.assert_frame_equal(ep, t.query("episode == 2").reset_index(drop=True))
    assert smoothness(t)["steps"] == int((t.failure.astype(str) == "none").sum())
    assert workspace_extent(t, min_visits=1)["cells"] > 0
    arcs = pd.read_parquet(out / "arcs.parquet")
    assert set(arcs.direction) == {"left"} and len(arcs) == 4 * 6  # 5 one-in/one-out steps from each grasp


def test_importing_twice_gives_the_same_store(tmp_path):
    files = [write_testpaths(tmp_path), manual(tmp_path, 0, make_states(40))]
    a = import_t42(files, "t", tmp_path / "a")
    b = import_t42(files, "t", tmp_path / "b")
    assert a["key"] == b["key"]
    for name in ("dataset-4.parquet", "steps.parquet", "arcs.parquet", "ep_000003.parquet"):
        assert sha256_file(tmp_path / "a" / name) == sha256_file(tmp_path / "b" / name)
    import_t42(files, "t", tmp_path / "a")  # again into the same directory: replaced in place
    assert sha256_file(tmp_path / "a" / "dataset-4.parquet") == sha256_file(tmp_path / "b" / "dataset-4.parquet")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


BAD = {
    "states of 12 columns": ([[actions(8)], [make_states(8)[:, :12]], "x", [True]], r"states\[0\]: expected"),
    "a missing entry": ([[actions(8)], [make_states(8)], "x"], r"expected \[action_seqs, states, name"),
    "flags of another length": ([[actions(8)], [make_states(8)], "x", [True, False]], "success_flags differ"),
    "a flag that is no bool": ([[actions(8)], [make_states(8)], "x", ["yes"]], r"success_flags\[0\]: expected a bool"),
    "actions of 3 columns": ([make_states(8), np.zeros((8, 3))], "actions: expected"),
    "a non-finite state": ([make_states(8) * np.r_[np.nan, np.ones(7)][:, None], actions(8)],
                           "states: holds non-finite"),
    "no list": ({"states": 1}, "got dict"),
    "too short": ([make_states(3), actions(3)], "fewer than 2 control steps"),
    "no rows": ([make_states(0), actions(0)], "fewer than 2 control steps"),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_input_names_the_file_and_field_and_writes_nothing(tmp_path, case):
    obj, message = BAD[case]
    bad = dump(tmp_path / "bad.pkl", obj)
    with pytest.raises(RecordingError, match=message) as err:
        import_t42([write_testpaths(tmp_path), bad], "t", tmp_path / "store")
    assert str(bad) in str(err.value)
    assert not (tmp_path / "store").exists()


def test_a_failed_import_leaves_the_earlier_one_intact(tmp_path):
    out = tmp_path / "store"
    good = write_testpaths(tmp_path)
    import_t42([good], "t", out)
    before = sha256_file(out / "dataset-3.parquet")
    bad = dump(tmp_path / "bad.pkl", [make_states(8), np.zeros((8, 3))])
    with pytest.raises(RecordingError):
        import_t42([good, bad], "t", out)
    assert sha256_file(out / "dataset-3.parquet") == before and load_recorded(out).meta["episodes"] == 3
    foreign = tmp_path / "other"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="no earlier import"):
        import_t42([good], "t", foreign)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_the_same_file_twice_and_a_bad_name_are_refused(tmp_path):
    good = write_testpaths(tmp_path)
    copy = tmp_path / "copy.pkl"
    copy.write_bytes(good.read_bytes())
    with pytest.raises(ValueError, match="the same content"):
        import_t42([good, copy], "t", tmp_path / "store")
    with pytest.raises(ValueError, match="name"):
        import_t42([good], "../t", tmp_path / "store")


def test_the_import_command_records_provenance(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="bench-critic")
    add_import_parser(parser.add_subparsers(dest="cmd", required=True))
    commit = "c" * 40
    files = [str(write_testpaths(tmp_path)), str(manual(tmp_path, 3, make_states(40)))]
    args = parser.parse_args(["import", "t42", *files, "--name", "cyl35", "--out", str(tmp_path / "store"),
                              "--repository", "avishais/t42_autonomous_system", "--commit", commit])
    assert args.func(args) == 0
    assert "4 episodes" in capsys.readouterr().out
    meta = json.loads((tmp_path / "store" / "dataset-4.json").read_text())
    assert [s["path"] for s in meta["sources"]] == ["hand_control/data/dataset/testpaths_cyl35_d_v0.pkl",
                                                    "rollout_t42/manual_rolls/manual_path_cyl35_3.pkl"]
    assert {s["commit"] for s in meta["sources"]} == {commit}
    assert [s["kind"] for s in meta["sources"]] == ["testpaths", "manual"]
    assert meta["sources"][0]["sha256"] == sha256_file(tmp_path / "testpaths_cyl35_d_v0.pkl")


def walk_states(n: int, rng) -> np.ndarray:
    """(n, 13) recorder rows of a random walk: a fresh camera frame every other row, loads of opposite signs."""
    s = np.zeros((n, 13))
    xy = np.cumsum(rng.normal(0.0, 0.3, size=(n // 2 + 1, 2)), axis=0) + [0.0, 100.0]
    s[:, :2] = np.repeat(xy, 2, axis=0)[:n]
    s[:, 3:11] = 0.01 * np.arange(1, 9)
    s[:, 11] = 100 + np.cumsum(rng.normal(0, 1, n))
    s[:, 12] = -100 - np.cumsum(rng.normal(0, 1, n))
    return s


def test_a_scenario_runs_its_data_only_kinds_on_a_recorded_system_and_refuses_rollouts(tmp_path, capsys):
    """``data.recorded: NAME`` puts an imported recording where the simulated hand's data were: a model study runs
    on it (its models keyed by the recording), the instrument names it; a planning run is refused up front."""
    from bench_critic.cli import main
    from bench_critic.scenario import load_scenario
    from bench_critic.tracking.rundir import read_manifest
    from bench_critic.tracking.tables import read_table

    from conftest import SCENARIOS

    rng = np.random.default_rng(3)
    walks = [walk_states(240, rng) for _ in range(8)]
    for w in walks[::2]:  # half of them dropped: the camera's last frame repeated to the end
        w[-10:, :11] = w[-11, :11]
    files = [manual(tmp_path, k, w) for k, w in enumerate(walks)]
    cache = tmp_path / "cache"
    summary = import_t42(files, "toy", cache / "recorded" / "toy")
    sets = ["data.recorded=toy", "models.transition.train.max_epochs=5", "models.classifier.train.max_epochs=5"]
    args = [arg for s in sets for arg in ("--set", s)]
    out = tmp_path / "run"
    assert main(["run", str(SCENARIOS / "model_data_sweep.yaml"), "--profile", "quick", *args, "--workers", "1",
                 "--no-progress", "--cache-dir", str(cache), "--out", str(out)]) == 0
    manifest = read_manifest(out)
    assert manifest["resolved"]["data"]["recorded"] == "toy" and manifest["cache_keys"]["data"] == summary["key"]
    instrument = json.loads((out / "instrument.json").read_text())
    assert instrument["hand"]["model"] == "recorded toy" and "ratio_to_zero_change" in instrument["learnability"]
    assert len(read_table(out / "sweep")) > 0 and "System: the recorded toy" in (out / "report.md").read_text()
    capsys.readouterr()
    assert main(["run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", "--set", "data.recorded=toy",
                 "--no-progress", "--cache-dir", str(cache), "--out", str(tmp_path / "planning")]) == 2
    err = capsys.readouterr().err
    assert "data.recorded: the planning kind rolls its plans out on the hand" in err and "model_data_sweep" in err
    assert not (tmp_path / "planning").exists()
    # A name nothing was imported under: the error says how to import it.
    assert main(["run", str(SCENARIOS / "model_data_sweep.yaml"), "--profile", "quick", "--set",
                 "data.recorded=absent", "--no-progress", "--cache-dir", str(cache)]) == 1
    assert "bench-critic import t42 FILES... --name absent" in capsys.readouterr().err
    # A simulated scenario's resolved form (and so its hash) does not carry the field.
    assert "recorded" not in load_scenario(SCENARIOS / "horseshoe.yaml", "quick").model_dump(mode="json")["data"]
