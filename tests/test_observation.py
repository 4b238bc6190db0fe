import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench_critic.data.episodes import COLUMNS, FAILURE_KINDS, EpisodeTask, run_episode
from bench_critic.data.store import Dataset, data_key
from bench_critic.evaluation.rollouts import roll_out
from bench_critic.hand.observation import ObservationConfig, observe
from bench_critic.hand.spec import HANDS
from bench_critic.planning.problem import Problem
from bench_critic.real.instrument import learnability_summary, model_errors
from bench_critic.scenario import PROFILES, ScenarioError, load_scenario
from bench_critic.seeding import stream
from bench_critic.workspace import Workspace

from conftest import SCENARIOS, suite_quick

ROOT = Path(__file__).resolve().parents[1]
CAMERA = ObservationConfig(quantisation_mm=0.43, noise_mm=0.36, repeat_probability=0.42,
                           load_dropout_probability=0.059, load_dropout_below_n=1.61)


def trajectory(n: int = 400) -> np.ndarray:
    t = np.arange(n)
    return np.column_stack([0.13 * t + 0.01, -100 + 5 * np.sin(t / 50), 5 + np.sin(t / 7), 1.0 + 0.01 * t])


def test_off_is_the_true_state_bit_for_bit_and_draws_nothing():
    s = trajectory()
    for config in (None, ObservationConfig(), ObservationConfig(load_dropout_below_n=2.0)):
        rng = np.random.default_rng(5)
        before = rng.bit_generator.state
        out = observe(s, config, rng)
        assert out is not s and np.array_equal(out, s) and out.tobytes() == s.tobytes()
        assert rng.bit_generator.state == before
    assert not ObservationConfig().enabled and CAMERA.enabled


def test_an_unset_or_off_observation_leaves_every_shipped_scenario_unchanged():
    for path in sorted(Path(SCENARIOS).glob("*.yaml")):
        for profile in PROFILES:
            for hand in HANDS:
                sc = load_scenario(path, profile, hand=hand)
                assert "observation" not in sc.hand.model_dump(mode="json")
                off = load_scenario(path, profile, hand=hand, sets=["hand.observation.noise_mm=0"])
                assert off.hand.observation is not None
                assert (off.digest(), data_key(off)) == (sc.digest(), data_key(sc)), (path, profile, hand)


def test_an_observation_that_is_on_changes_the_data_key():
    sc = suite_quick()
    on = suite_quick(sets=["hand.observation.quantisation_mm=0.43"])
    assert on.hand.observation.quantisation_mm == 0.43
    assert data_key(on) != data_key(sc) and on.digest() != sc.digest()


def test_quantisation_puts_positions_on_the_grid():
    out = observe(trajectory(), ObservationConfig(quantisation_mm=0.43, noise_mm=0.3), np.random.default_rng(0))
    k = out[:, :2] / 0.43
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert np.abs(out[:, :2] - trajectory()[:, :2]).max() < 0.43 / 2 + 5 * 0.3
    np.testing.assert_array_equal(out[:, 2:], trajectory()[:, 2:])  # loads untouched without dropouts


def test_repeats_show_the_previous_observed_position():
    s = trajectory(2000)
    out = observe(s, ObservationConfig(repeat_probability=0.4), np.random.default_rng(1))
    same = np.all(out[1:, :2] == out[:-1, :2], axis=1)
    fresh = np.all(out[:, :2] == s[:, :2], axis=1)
    assert fresh[0] and np.all(same | fresh[1:])  # each state is either the true one or its predecessor's
    assert 0.35 < same.mean() < 0.45
    assert np.any(same[1:] & same[:-1])  # repeats chain into runs of the last fresh reading
    stuck = observe(s, ObservationConfig(repeat_probability=1.0), np.random.default_rng(1))
    assert np.all(stuck[:, :2] == s[0, :2]) and np.array_equal(stuck[:, 2:], s[:, 2:])


def test_load_dropouts_read_zero_only_below_the_threshold():
    s = trajectory(4000)
    out = observe(s, ObservationConfig(load_dropout_probability=0.5, load_dropout_below_n=3.0),
                  np.random.default_rng(2))
    zero = out[:, 2:] == 0
    assert zero.any() and np.all(s[:, 2:][zero] < 3.0)
    np.testing.assert_array_equal(out[:, 2:][~zero], s[:, 2:][~zero])
    np.testing.assert_array_equal(out[:, :2], s[:, :2])


def test_the_observation_is_seeded():
    s = trajectory()
    a = observe(s, CAMERA, np.random.default_rng(3))
    assert np.array_equal(a, observe(s, CAMERA, np.random.default_rng(3)))
    assert not np.array_equal(a, observe(s, CAMERA, np.random.default_rng(4)))


def test_an_observed_episode_keeps_the_true_failure_and_labels(tiny_scenario):
    sc = tiny_scenario
    on = suite_quick({"data": {"episodes": 4, "max_steps": 60}, "hand": {"observation": CAMERA.model_dump()}})
    for index in (0, 1):
        plain = run_episode(EpisodeTask(sc.hand, sc.data, sc.seed, index))
        seen = run_episode(EpisodeTask(on.hand, on.data, on.seed, index))
        pd.testing.assert_frame_equal(plain[["episode", "step", "u_left", "u_right", "failure", "fail_label"]],
                                      seen[["episode", "step", "u_left", "u_right", "failure", "fail_label"]])
        cols = ["x_mm", "y_mm", "load_left_n", "load_right_n"]
        true = np.vstack([plain[cols].to_numpy(), plain[[f"next_{c}" for c in cols]].to_numpy()[-1:]])
        expected = observe(true, CAMERA, np.random.default_rng(stream(sc.seed, "data", index, 2)))
        np.testing.assert_array_equal(seen[cols].to_numpy(), expected[:-1])
        np.testing.assert_array_equal(seen[[f"next_{c}" for c in cols]].to_numpy(), expected[1:])


def test_rollouts_measure_the_observed_positions(tiny_scenario):
    sc = tiny_scenario
    on = suite_quick({"data": {"episodes": 4, "max_steps": 60}, "hand": {"observation": CAMERA.model_dump()}})
    actions = np.tile([0.5, 0.5], (30, 1))
    start = np.array([0.0, -100.0, 5.0, 5.0])
    ws = Workspace.from_positions(np.array([[x, y] for x in range(-40, 41) for y in range(-130, -59)], float), 2.0, 1)
    problem = Problem(start=start, goal_center=[0.0, -95.0], goal_radius=1.5, obstacles=[], workspace=ws,
                      success_radius=4.0)
    planned = np.tile(start, (31, 1))
    plain = roll_out(sc.hand, sc.seed, actions, planned, problem, 2, (7,))
    seen = roll_out(on.hand, on.seed, actions, planned, problem, 2, (7,))
    for k, (p, s) in enumerate(zip(plain, seen, strict=True)):
        expected = observe(p.states, CAMERA, np.random.default_rng(stream(sc.seed, "rollout_observation", 7, k)))
        np.testing.assert_array_equal(s.states, expected)
        np.testing.assert_array_equal(s.positions, expected[:, :2])
        assert s.rmse_mm != p.rmse_mm


@pytest.mark.parametrize(("setting", "field"), [("noise_mm=-0.1", "noise_mm"),
                                                 ("quantisation_mm=-1", "quantisation_mm"),
                                                 ("repeat_probability=1.5", "repeat_probability"),
                                                 ("load_dropout_probability=-0.2", "load_dropout_probability"),
                                                 ("load_dropout_below_n=0", "load_dropout_below_n"),
                                                 ("repeats=0.5", "repeats")])
def test_bad_settings_fail_naming_the_field(setting, field):
    with pytest.raises(ScenarioError, match=f"hand.observation.{field}"):
        suite_quick(sets=[f"hand.observation.{setting}"])
    with pytest.raises(ValueError, match=field):
        ObservationConfig.model_validate({setting.split("=")[0]: float(setting.split("=")[1])})


def test_observe_refuses_a_malformed_trajectory():
    with pytest.raises(ValueError, match="T \\+ 1, 4"):
        observe(np.zeros((5, 3)), CAMERA, np.random.default_rng(0))
    with pytest.raises(ValueError, match="finite"):
        observe(np.full((5, 4), np.nan), CAMERA, np.random.default_rng(0))


def _script():
    spec = importlib.util.spec_from_file_location("observation_model", ROOT / "scripts" / "observation_model.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def smooth_dataset(n_eps: int = 3, n: int = 130, step_mm: float = 0.13, config=None) -> Dataset:
    """Episodes of a smooth slow motion (``trajectory``'s, shifted per episode), loads as in ``trajectory``,
    read through ``observe(config)``; each episode ends in a drop."""
    frames = []
    for e in range(n_eps):
        s = trajectory(n + 1)
        s[:, 0] = step_mm * np.arange(n + 1) + e
        s = observe(s, config, np.random.default_rng(e))
        u = np.column_stack([np.ones(n), np.zeros(n)])
        fail = ["none"] * (n - 1) + ["drop"]
        frames.append(pd.DataFrame({
            "episode": e, "step": np.arange(n), "x_mm": s[:-1, 0], "y_mm": s[:-1, 1], "load_left_n": s[:-1, 2],
            "load_right_n": s[:-1, 3], "u_left": u[:, 0], "u_right": u[:, 1], "next_x_mm": s[1:, 0],
            "next_y_mm": s[1:, 1], "next_load_left_n": s[1:, 2], "next_load_right_n": s[1:, 3],
            "failure": pd.Categorical(fail, categories=FAILURE_KINDS), "fail_label": 0}))
    return Dataset(pd.concat(frames, ignore_index=True)[list(COLUMNS)])


class StillModel:
    def predict(self, states, actions):
        return np.array(states, float)

    def rollout(self, starts, actions):
        return np.repeat(np.asarray(starts, float)[:, None], actions.shape[1] + 1, axis=1)


def test_the_study_rebuilds_byte_identically_from_its_tables_alone(tmp_path):
    import filecmp
    import json
    import shutil

    from bench_critic.cli import main

    mod = _script()
    # Raw recorder rows (13 columns: x, y, ..., loads in 11 and 12) of a camera with the sized settings.
    raw = []
    for e in range(3):
        rows = np.zeros((400, 13))
        rows[:, [0, 1, 11, 12]] = observe(trajectory(400) * [1, 1, 10, 10], CAMERA, np.random.default_rng(10 + e))
        raw.append(rows)
    measured = mod.measure(raw)
    assert measured["rows"] == 1200 and measured["episodes"] == 3
    assert 0.42 < measured["pixel_mm"] < 0.44 and 0.35 < measured["repeat_share"] < 0.6
    plain = smooth_dataset()
    values, calibration = mod.size(measured, plain.table)
    assert values["quantisation_mm"] == round(measured["pixel_mm"], 2) and len(calibration["rounds"]) == 3
    assert values["repeat_probability"] == pytest.approx(CAMERA.repeat_probability, abs=0.06)  # the sizing finds it
    observed = smooth_dataset(config=ObservationConfig(**values))
    real = smooth_dataset(n_eps=2, n=140, step_mm=0.3, config=CAMERA)
    data = {mod.SYSTEMS[0]: (real, 0.4), mod.SYSTEMS[1]: (plain, 0.05), mod.SYSTEMS[2]: (observed, 0.05)}
    rng = np.random.default_rng(3)
    learn = {s: {**learnability_summary([model_errors(StillModel(), ds, 100, 20, rng)], rng=rng),
                 "protocol": f"protocol {k}"} for k, (s, (ds, _)) in enumerate(data.items())}
    params = {"measured": measured, "calibration": calibration, "values": values,
              "sets": [f"hand.observation.{k}={v}" for k, v in values.items()],
              "observed_check": mod.observed_check(observed.table)}
    keys = {s: f"key{k}" for k, s in enumerate(data)}
    sources = [{"repository": "avishais/t42_autonomous_system", "path": "rollout_t42/x.pkl", "commit": "c" * 40,
                "sha256": "ef" * 32, "bytes": 7}]
    out, tables, rebuilt = tmp_path / "study", tmp_path / "tables", tmp_path / "rebuilt"
    readme = mod.write_study(out, "OMP_NUM_THREADS=1 python scripts/observation_model.py --out study", None,
                             params=params, inst=mod.instrument_frame(data, learn, {}, 200),
                             views=mod.pipeline_views(real.table, plain.table, values, 0.05),
                             systems=mod.study_systems(data, keys, learn, {}), sources=sources)
    written = sorted(f.name for f in out.iterdir())
    assert written == ["README.md", "imported_view.csv", "instrument.csv", "manifest.json", "parameters.json"]
    tables.mkdir()
    for f in written[1:]:
        shutil.copy(out / f, tables / f)
    assert main(["report", str(tables), "--out", str(rebuilt)]) == 0
    match, mismatch, errors = filecmp.cmpfiles(out, rebuilt, written, shallow=False)
    assert match == written and not mismatch and not errors
    assert (rebuilt / "README.md").read_text() == readme

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "observation_model" and manifest["status"] == "complete"
    assert manifest["settings"]["pixel_bin_mm"] == [0.35, 0.5] and manifest["wall_s"] is None
    assert "`OMP_NUM_THREADS=1 python scripts/observation_model.py --out study`" in readme
    assert "wall time not recorded" in readme
    assert f"data keys {mod.SYSTEMS[1]}: `key1`, {mod.SYSTEMS[2]}: `key2`" in readme and "key `key0`" in readme
    assert f"| `quantisation_mm` | {values['quantisation_mm']} | " in readme
    assert f"| `noise_mm` | {values['noise_mm']} | " in readme
    assert f"Measured on {measured['rows']:,} raw 10 Hz rows of 3 recorded episodes" in readme
    assert "Sets: " + " ".join(f"`{s}`" for s in params["sets"]) + "." in readme
    inst = pd.read_csv(out / "instrument.csv")
    ratio = inst.set_index(["system", "figure"])["value"]
    assert ratio[(mod.SYSTEMS[2], "learnability ratio model / no change")] == pytest.approx(1.0)
    assert (f"rises from {ratio[(mod.SYSTEMS[1], 'learnability ratio model / no change')]:.2f} to "
            f"{ratio[(mod.SYSTEMS[2], 'learnability ratio model / no change')]:.2f}") in readme
    views = pd.read_csv(out / "imported_view.csv")
    assert list(views["transitions"])[0] == len(real.table)
    assert f"| {views['system'][1]} | {views['transitions'][1]:,} | {views['step_mm_median'][1]:.3f} [" in readme
    assert f"| avishais/t42_autonomous_system | `rollout_t42/x.pkl` | `cccccccccccc` | 7 | `{'ef' * 32}` |" in readme
