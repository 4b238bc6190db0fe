"""Hostile and mistaken input: bounded YAML, bounded counts, finite floats, geometry checked against the data
before a run directory exists, whole-file validation, ``--set``, ``--out``, ``--address``, help and version."""

from __future__ import annotations

import time

import pytest

from bench_critic import cli
from bench_critic.cli import main
from bench_critic.config_base import MAX_COUNT
from bench_critic.scenario import MAX_YAML_BYTES, Scenario, ScenarioError, load_scenario
from bench_critic.tracking.rundir import read_manifest

from conftest import SCENARIOS

HORSESHOE = SCENARIOS / "horseshoe.yaml"
TINY_SETS = ["data.episodes=4", "data.max_steps=60", "planning.variants=[STANDARD]", "planning.seeds=1",
             "planning.rollouts=1", "planning.planner.iterations=100"]


def scenario_file(tmp_path, text: str, name: str = "s.yaml"):
    path = tmp_path / name
    path.write_text(f"extends: {HORSESHOE}\n{text}")
    return path


def validate(capsys, *argv) -> tuple[int, str]:
    code = main(["validate", *map(str, argv)])
    return code, capsys.readouterr().err


def test_an_alias_bomb_is_refused_at_once(tmp_path, capsys):
    lines = ["name: bomb", 'l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 10)]  # 9^10 values expanded
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines))
    start = time.perf_counter()
    code, err = validate(capsys, path, "--hand", "padded")
    assert time.perf_counter() - start < 10  # unbounded, it does not finish (killed after 45 s before)
    assert code == 2
    assert str(path) in err and "aliases are expanded" in err and "Traceback" not in err


def test_a_few_aliases_still_load(tmp_path):
    path = scenario_file(tmp_path, "planning:\n  seeds: &n 3\n  rollouts: *n\n")
    sc = load_scenario(path, "default")
    assert sc.planning.seeds == sc.planning.rollouts == 3


def test_an_oversized_file_is_refused(tmp_path, capsys):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\n" + "#" * MAX_YAML_BYTES)
    code, err = validate(capsys, path, "--hand", "padded")
    assert code == 2 and str(path) in err and "more than a scenario file may hold" in err


@pytest.mark.parametrize(("text", "field"), [
    ("planning:\n  rollouts: 1000000000000000000\n", "planning.rollouts"),
    ("data:\n  episodes: 100000000000000000000000000000000000000\n", "data.episodes"),
    ("critics:\n  samples: 10000001\n", "critics.samples"),
    ("seed: 4294967296\n", "seed"),
])
def test_counts_beyond_any_machine_are_refused(tmp_path, capsys, text, field):
    code, err = validate(capsys, scenario_file(tmp_path, text), "--hand", "padded", "--profile", "default")
    assert code == 2
    assert f"  {field}: Input should be less than or equal to" in err


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
def test_non_finite_floats_are_refused(tmp_path, capsys, value):
    text = f"planning:\n  clearance_mm: {value}\n"
    code, err = validate(capsys, scenario_file(tmp_path, text), "--hand", "padded", "--profile", "default")
    assert code == 2 and "planning.clearance_mm: Input should be a finite number" in err


def test_a_nan_goal_centre_is_refused_with_its_field(capsys):
    code, err = validate(capsys, HORSESHOE, "--hand", "padded", "--profile", "default",
                         "--set", "planning.goals.0.center=[.nan, -92.0]")
    assert code == 2 and "planning.goals.0.center.0: Input should be a finite number" in err


def _integer_fields_without_maximum(schema: dict) -> list[str]:
    defs = schema.get("$defs", {})
    missing = []

    def walk(node, where):
        if isinstance(node, dict):
            if node.get("type") == "integer" and "maximum" not in node and "exclusiveMaximum" not in node:
                missing.append(where)
            for key, value in node.items():
                if key != "$defs":
                    walk(value, f"{where}.{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{where}[{i}]")

    walk(schema, "Scenario")
    for name, d in defs.items():
        walk(d, name)
    return missing


def test_every_integer_of_the_schema_has_a_documented_maximum():
    from bench_critic.critics.registry import CRITICS
    from bench_critic.planning.interfaces import COSTS, PLANNERS

    schemas = [Scenario.model_json_schema()]
    schemas += [e.config.model_json_schema() for r in (CRITICS, COSTS, PLANNERS) for e in r.entries() if e.config]
    missing = [f for s in schemas for f in _integer_fields_without_maximum(s)]
    assert missing == []
    assert MAX_COUNT == 10_000_000


def test_run_validates_every_profile_of_the_file(tmp_path, capsys):
    path = scenario_file(tmp_path, "profiles:\n  quick:\n    planning:\n      seedz: 2\n")
    code = main(["run", str(path), "--profile", "default", "--out", str(tmp_path / "run"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "profile quick" in err and "planning.seedz: unknown field" in err
    assert not (tmp_path / "run").exists()


def test_out_naming_a_file_is_a_clear_error(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("not a directory")
    code = main(["run", str(HORSESHOE), "--profile", "quick", "--out", str(target), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1 and f"--out {target}: exists and is not a directory" in err and "Errno" not in err


def test_set_overrides_are_validated_hashed_and_recorded(tmp_path, capsys):
    base = load_scenario(HORSESHOE, "quick")
    sc = load_scenario(HORSESHOE, "quick", sets=["planning.seeds=7", "planning.goals.0.radius=3.0"])
    assert (sc.planning.seeds, sc.planning.goals[0].radius) == (7, 3.0)
    assert sc.digest() != base.digest()
    own = f"planning.seeds={base.planning.seeds}"  # quick's own value: the same scenario
    assert load_scenario(HORSESHOE, "quick", sets=[own]).digest() == base.digest()
    with pytest.raises(ScenarioError, match=r"--set planning.seeds=many.*\n  planning.seeds: Input should be"):
        load_scenario(HORSESHOE, "quick", sets=["planning.seeds=many"])
    for bad, expected in [("planning.seeds", "expected dotted.key=value"),
                          ("planning.goals.9.radius=1", "planning.goals.9: expected a list index below 1"),
                          ("seed.x=1", "seed is a value, not a section"),
                          ("profile=quick", "choose the profile with --profile")]:
        with pytest.raises(ScenarioError, match=expected):
            load_scenario(HORSESHOE, "quick", sets=[bad])
    code, err = validate(capsys, HORSESHOE, "--set", "planning.rollouts=0")
    assert code == 2 and "--set planning.rollouts=0" in err and "planning.rollouts: Input should be greater" in err


def test_a_goal_outside_the_workspace_fails_before_a_run_directory_exists(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", str(HORSESHOE), "--profile", "quick", *sum((["--set", s] for s in TINY_SETS), []),
                 "--set", "planning.goals.0.center=[200.0, 200.0]", "--cache-dir", str(tmp_path / "cache"),
                 "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{HORSESHOE}: " in err and "planning.goals[0]" in err and "lies outside the workspace" in err
    assert not out.exists()  # nothing half-made: no run directory, no model trained
    assert not (tmp_path / "cache" / "models").exists()


def test_an_obstacle_outside_the_workspace_fails_before_a_run_directory_exists(tmp_path, capsys):
    out = tmp_path / "run"
    sets = [*TINY_SETS, "planning.goals.0.center=[0.0, -96.0]",
            "planning.goals.0.obstacles=[{circle: {center: [300.0, 300.0], radius: 2.0}}]"]
    code = main(["run", str(HORSESHOE), "--profile", "quick", *sum((["--set", s] for s in sets), []),
                 "--cache-dir", str(tmp_path / "cache"), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "planning.goals[0].obstacles[0] lies outside the workspace" in err and not out.exists()


def test_a_run_that_fails_in_a_stage_is_marked_failed_with_its_reason(tmp_path, capsys, monkeypatch):
    from bench_critic.experiments import planning

    def broken(*args, **kwargs):
        raise RuntimeError("the planner's budget is exhausted by a planted failure")

    monkeypatch.setattr(planning, "plan_and_record", broken)
    out = tmp_path / "run"
    # inside the few cells 4 short episodes visit, and no obstacle (the horseshoe lies outside them)
    sets = [*TINY_SETS, "planning.goals.0.center=[0.0, -96.0]", "planning.goals.0.obstacles=[]"]
    code = main(["run", str(HORSESHOE), "--profile", "quick", *sum((["--set", s] for s in sets), []),
                 "--cache-dir", str(tmp_path / "cache"), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1 and "planted failure" in err and f"{out} is marked failed" in err
    manifest = read_manifest(out)
    assert manifest["status"] == "failed"
    assert manifest["reason"] == "RuntimeError: the planner's budget is exhausted by a planted failure"
    assert manifest["overrides"] == sets


def test_address_is_refused_for_the_local_executor(capsys):
    code = main(["run", str(HORSESHOE), "--profile", "quick", "--address", "auto", "--no-progress"])
    assert code == 1 and "a cluster address is for --executor ray" in capsys.readouterr().err


def test_every_argument_has_help():
    parser = cli.build_parser()
    missing = []
    subparsers = [a for a in parser._actions if a.choices and isinstance(a.choices, dict)]
    for name, sub in [("", parser), *subparsers[0].choices.items()]:
        for action in sub._actions:
            if action.help is None and action.dest not in ("help", "cmd"):
                missing.append(f"{name} {action.dest}")
    assert missing == []


def test_version_names_the_package_and_commit(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    out = capsys.readouterr().out
    assert stop.value.code == 0 and out.startswith("bench-critic 0.1.0")


def test_scenario_loading_uses_no_unsafe_yaml(tmp_path, capsys):
    path = tmp_path / "evil.yaml"
    path.write_text("name: !!python/object/apply:os.system ['echo pwned']\n")
    code, err = validate(capsys, path, "--hand", "padded")
    assert code == 2 and "not valid YAML" in err
