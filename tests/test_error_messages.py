"""What a person reads when a scenario is wrong: broken files and ``--set`` values through ``bench-critic validate``
-- each mistake once, naming the file, the field and what was expected, short, with no configuration dumped."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from bench_critic.cli import main

from conftest import SCENARIOS

HORSESHOE = SCENARIOS / "horseshoe.yaml"
MAX_LINE = 300
PREFIX = "bench-critic: error: "

# (file name, its text (``{H}``: the shipped horseshoe), the field's path as printed, what was expected)
BROKEN = [
    ("no_section", "name: x\nkind: planning\n", "planning", "missing: kind 'planning' needs a planning section"),
    ("foreign_section", "extends: {H}\nmodel_sweep: {{}}\n", "model_sweep", "only read by kind 'model_data_sweep'"),
    ("wrong_type", "extends: {H}\ndata:\n  episodes: forty\n", "data.episodes", "valid integer (got 'forty')"),
    ("not_coerced", "extends: {H}\nseed: true\n", "seed", "valid integer (got True)"),
    ("section_number", "extends: {H}\nexecution: 3\n", "execution", "should be an object (got 3)"),
    ("profiled_number", "extends: {H}\ncritics: 3\n", "critics", "expected a mapping of its fields, got 3"),
    ("section_list", "extends: {H}\nplanning: [1, 2]\n", "planning", "expected a mapping of its fields, got [1, 2]"),
    ("out_of_range", "extends: {H}\nexecution: {{workers: 0}}\n", "execution.workers", "greater than 0 (got 0)"),
    ("unknown_key", "extends: {H}\nplanning:\n  seedz: 2\n", "planning.seedz", "unknown field"),
    ("unknown_section", "extends: {H}\ncritc: {{}}\n", "critc", "unknown field"),
    ("nested_key", "extends: {H}\nplanning:\n  planner: {{iteratons: 3}}\n", "planning.planner.iteratons",
     "unknown field"),
    ("unknown_kind", "extends: {H}\nkind: plannin\n", "kind", "unknown scenario kind 'plannin'; expected one of"),
    ("unknown_executor", "extends: {H}\nexecution: {{executor: slurm}}\n", "execution.executor",
     "unknown executor 'slurm'; expected one of local, ray"),
    ("unknown_hand", "extends: {H}\nhand: {{model: nope}}\n", "hand.model", "unknown hand model 'nope'"),
    ("unknown_variant", "extends: {H}\nplanning:\n  variants: [STANDARD, Q-CRITIC]\n", "planning.variants.1",
     "unknown variant 'Q-CRITIC': expected STANDARD, a registered critic"),
    ("unknown_planner", "extends: {H}\nplanning:\n  planner: {{name: NOPE}}\n", "planning.planner",
     "unknown planner 'NOPE'; expected one of tree"),
    ("unknown_cost", "extends: {H}\nplanning:\n  variants: [{{name: X, cost: NOPE, critic: CRITIC}}]\n",
     "planning.variants.0", "unknown cost 'NOPE'; expected one of"),
    ("unknown_critic_options", "extends: {H}\ncritics:\n  options: {{NOPE: {{}}}}\n", "critics.options",
     "unknown critic 'NOPE'; expected one of CRITIC"),
    ("critic_option", "extends: {H}\ncritics:\n  options: {{H-CRITIC: {{neighbour_index: bogus}}}}\n",
     "critics.options.H-CRITIC.neighbour_index", "Input should be 'auto', 'kdtree', 'brute' or 'hnsw' (got 'bogus')"),
    ("critic_option_key", "extends: {H}\ncritics:\n  options: {{H-CRITIC-R: {{hnsw: {{mm: 3}}}}}}\n",
     "critics.options.H-CRITIC-R.hnsw.mm", "unknown field"),
    ("unknown_profile", "extends: {H}\nprofiles: {{fast: {{}}}}\n", "profiles", "unknown profile 'fast'"),
    ("unknown_hand_section", "extends: {H}\nhands: {{four-finger: {{}}}}\n", "hands", "unknown hand model"),
    ("missing_field", "extends: {H}\nplanning:\n  goals: [{{center: [1, -90], obstacles: [{{horseshoe: "
     "{{center: [1, -90]}}}}]}}]\n", "planning.goals.0.obstacles.0.horseshoe.inner_radius", "Field required"),
    ("one_hand", "extends: {H}\nhands:\n  rigid-palm:\n    planning: {{seedz: 3}}\n", "planning.seedz",
     "(profile quick, hand rigid-palm):"),
    ("in_a_profile", "extends: {H}\nprofiles:\n  paper:\n    data: {{max_steps: 0}}\n", "data.max_steps",
     "(profile paper):"),
    ("bad_yaml", "name: [x\n", "line 2, column 1", "not valid YAML"),
    ("twice", "name: x\nseed: 1\nseed: 2\n", "line 3, column 1", "duplicate key 'seed'"),
    ("no_part", "name: x\nextends: nowhere.yaml\n", "extends", "no such file 'nowhere.yaml'"),
]
# (--set value, the field, what was expected): mistakes of the command line, against the shipped horseshoe
BAD_SETS = [
    ("planning.seeds=many", "planning.seeds", "valid integer (got 'many')"),
    ("planning.goals.9.radius=1", "planning.goals.9", "expected a list index below 1"),
    ("seed.x=1", "seed", "is a value, not a section"),
    ("planning.seeds", "--set 'planning.seeds'", "expected dotted.key=value"),
    ("profile=quick", "--set profile", "choose the profile with --profile"),
    ("data.episodes=[1, 2", "--set data.episodes", "is not valid YAML"),
    (f"planning.variants=[{'A' * 500}]", "planning.variants.0", "unknown variant 'AAAA"),
]


def messages(stderr: str) -> list[str]:
    """The error messages of a validate run (each a first line and its indented field lines)."""
    assert "Traceback" not in stderr
    out: list[str] = []
    for line in stderr.splitlines():
        if line.startswith(PREFIX):
            out.append(line)
        elif out and line.startswith("  "):
            out[-1] += "\n" + line
    return out


def assert_readable(message: str, path: Path | str, field: str, expected: str) -> None:
    assert str(path) in message.splitlines()[0], message  # the file, on the first line
    assert f"{field}:" in message or f"{field} " in message, message  # the field's path
    assert expected in message, message  # what was expected
    assert max(len(line) for line in message.splitlines()) <= MAX_LINE, message
    assert "{'" not in message and "Value error" not in message, message  # no dump, no pydantic noise


def test_every_broken_file_gets_one_short_message_naming_file_field_and_expectation(tmp_path):
    paths = {}
    for name, text, _, _ in BROKEN:
        paths[name] = tmp_path / f"{name}.yaml"
        paths[name].write_text(text.format(H=HORSESHOE))
    exe = Path(sys.executable).with_name("bench-critic")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "bench_critic.cli"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(SCENARIOS.parent),
                                                                     os.environ.get("PYTHONPATH")]))}
    res = subprocess.run([*cmd, "validate", *map(str, paths.values())], capture_output=True, text=True, env=env,
                         timeout=300)
    assert res.returncode == 2
    found = messages(res.stderr)
    for name, _, field, expected in BROKEN:
        mine = [m for m in found if f"{paths[name]}:" in m.splitlines()[0]]
        assert len(mine) == 1, f"{name}: {mine}"  # once, whichever hands and profiles it holds for
        assert_readable(mine[0], paths[name], field, expected)
    assert len(found) == len(BROKEN)


def test_a_mistake_every_hand_shares_is_reported_once_without_naming_the_hands(tmp_path, capsys):
    path = tmp_path / "no_planning.yaml"
    shipped = yaml.safe_load(HORSESHOE.read_text())
    shipped["extends"] = str(SCENARIOS / "parts" / "hand.yaml")
    for section in (shipped, shipped["hands"]["rigid-palm"], *shipped["profiles"].values()):
        section.pop("planning", None)
    path.write_text(yaml.safe_dump(shipped))
    assert main(["validate", str(path)]) == 2
    [message] = messages(capsys.readouterr().err)
    assert message == (f"{PREFIX}{path}: invalid scenario (profile quick):\n"
                       "  planning: missing: kind 'planning' needs a planning section")


@pytest.mark.parametrize(("item", "field", "expected"), BAD_SETS, ids=[s[0][:30] for s in BAD_SETS])
def test_a_bad_set_value_gets_one_short_message_naming_file_field_and_expectation(capsys, item, field, expected):
    assert main(["validate", str(HORSESHOE), "--set", item]) == 2
    [message] = messages(capsys.readouterr().err)
    assert_readable(message, HORSESHOE, field, expected)


def test_many_set_overrides_are_counted_on_the_first_line(capsys):
    sets = [f"planning.goals.0.radius={r}" for r in (1, 2, 3, 4, 5, 6, 7, 8, 9)] + ["planning.seeds=0"]
    assert main(["validate", str(HORSESHOE), "--profile", "quick", *sum((["--set", s] for s in sets), [])]) == 2
    [message] = messages(capsys.readouterr().err)
    assert message.splitlines()[0] == f"{PREFIX}{HORSESHOE}: invalid scenario (profile quick, 10 --set overrides):"
    assert_readable(message, HORSESHOE, "planning.seeds", "greater than 0 (got 0)")


def test_report_on_a_copy_without_its_tables_names_the_missing_table(tmp_path, capsys):
    import shutil

    from conftest import ROOT

    copy = tmp_path / "run"
    result = ROOT / "results" / "critic_data_sweep" / "default"
    shutil.copytree(result, copy, ignore=shutil.ignore_patterns("*.parquet"))
    assert main(["report", str(copy)]) == 1
    err = capsys.readouterr().err
    assert f"{copy}/critic_sweep.parquet: no such table" in err and "stores its tables as parquet" in err
