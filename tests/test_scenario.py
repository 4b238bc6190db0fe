import subprocess
import sys
from pathlib import Path

import pytest

from bench_critic.hand.spec import HANDS
from bench_critic.scenario import PROFILES, ScenarioError, load_scenario

from conftest import SCENARIOS

SHIPPED = sorted(p for p in SCENARIOS.glob("*.yaml"))


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("hand", sorted(HANDS))
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_scenario_validates_in_every_profile_on_every_hand(path, hand):
    for profile in PROFILES:
        sc = load_scenario(path, profile, hand=hand)
        assert sc.profile == profile and sc.name and sc.hand.model == hand


def test_a_hand_section_applies_only_to_its_hand(tmp_path):
    path = write(tmp_path, "name: a\nseed: 3\nhands:\n  rigid-palm: {seed: 4}\n")
    assert load_scenario(path).seed == 3
    assert load_scenario(path, hand="rigid-palm").seed == 4
    bad = write(tmp_path, "name: a\nhands:\n  four-finger: {seed: 4}\n", "bad.yaml")
    with pytest.raises(ScenarioError, match="hands: unknown hand model 'four-finger'"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="hand 'padded'|unknown hand model|hand.model"):
        load_scenario(write(tmp_path, "name: a\nhand: {model: nope}\n", "nope.yaml"))


def test_profiles_scale_the_data_and_change_the_hash():
    quick = load_scenario(SCENARIOS / "horseshoe.yaml", "quick")
    default = load_scenario(SCENARIOS / "horseshoe.yaml", "default")
    paper = load_scenario(SCENARIOS / "horseshoe.yaml", "paper")
    assert quick.data.episodes < default.data.episodes < paper.data.episodes
    assert len({quick.digest(), default.digest(), paper.digest()}) == 3
    assert default.hand.grasp.grasp_load_n == 6.0  # from the shared part


def test_hash_ignores_execution_settings(tmp_path):
    a = load_scenario(write(tmp_path, "name: a\nexecution: {workers: 1}\n", "a.yaml"))
    b = load_scenario(write(tmp_path, "name: a\nexecution: {workers: 2, executor: ray}\n", "b.yaml"))
    assert a.digest() == b.digest()


PLAN = "name: x\nkind: planning\nplanning:\n  goals: [{center: [0, -70], obstacles: []}]\n"


@pytest.mark.parametrize("text, field, expected", [
    ("name: x\nhand:\n  variaton: {enabled: true}\n", "hand.variaton", "unknown field"),
    ("name: x\ndata:\n  episodes: forty\n", "data.episodes", "valid integer"),
    ("name: x\ndata:\n  episodes: -3\n", "data.episodes", "greater than 0"),
    ("name: x\nhand:\n  failure: {overload_n: 0}\n", "hand.failure.overload_n", "greater than 0"),
    ("name: x\ndata:\n  policy: {hold_steps: [30, 5]}\n", "data.policy", "low <= high"),
    ("description: no name\n", "name", "Field required"),
    ("name: x\nexecution: {executor: slurm}\n", "execution.executor", "expected one of local, ray"),
    ("name: x\nkind: planning\n", "planning", "missing: kind 'planning' needs a planning section"),
    (PLAN + "  variants: [STANDARD, Q-CRITIC]\n", "planning.variants.1", "unknown variant 'Q-CRITIC'"),
    (PLAN + "  seeds: -1\n", "planning.seeds", "greater than 0"),
    (PLAN.replace("[]", "[{circle: {center: [1, -70], radius: 3}}]"), "planning.goals.0", "inside obstacles[0]"),
    (PLAN.replace("[]", "[{cirle: {center: [1, -70], radius: 3}}]"), "planning.goals.0.obstacles.0.cirle",
     "unknown field"),
    (PLAN + "  planner: {duration: [8, 2]}\n", "planning.planner", "low <= high"),
])
def test_bad_fields_name_the_file_the_field_and_the_expectation(tmp_path, text, field, expected):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert str(path) in msg and f"{field}:" in msg and expected in msg


def test_errors_inside_a_profile_are_reported_with_the_profile(tmp_path):
    path = write(tmp_path, "name: x\nprofiles:\n  quick:\n    data: {max_steps: 0}\n")
    load_scenario(path)  # the default profile is fine
    with pytest.raises(ScenarioError, match=r"profile quick.*\n  data.max_steps: .*greater than 0"):
        load_scenario(path, "quick")


@pytest.mark.parametrize("text, expected", [
    ("name: x\n  bad: [indent\n", "not valid YAML at line"),
    ("- a\n- b\n", "expected a YAML mapping"),
    ("name: x\nprofiles: {fast: {}}\n", "unknown profile 'fast'"),
    ("name: x\nextends: nowhere.yaml\n", "no such file 'nowhere.yaml'"),
    ("name: x\nprofile: quick\n", "set by the loader"),
])
def test_malformed_files_get_one_clear_message(tmp_path, text, expected):
    with pytest.raises(ScenarioError, match=expected):
        load_scenario(write(tmp_path, text))


def test_undefined_profile_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="'paper' is not defined"):
        load_scenario(write(tmp_path, "name: x\n"), "paper")


def test_extends_merges_parts_under_the_file(tmp_path):
    write(tmp_path, "hand:\n  grasp: {grasp_load_n: 5.0, close_rate_rad_per_s: 2.0}\nseed: 4\n", "part.yaml")
    sc = load_scenario(write(tmp_path, "name: x\nextends: part.yaml\nhand:\n  grasp: {grasp_load_n: 7.0}\n"))
    assert sc.hand.grasp.grasp_load_n == 7.0 and sc.hand.grasp.close_rate_rad_per_s == 2.0 and sc.seed == 4


def test_circular_extends_is_refused(tmp_path):
    write(tmp_path, "extends: b.yaml\n", "a.yaml")
    write(tmp_path, "extends: a.yaml\n", "b.yaml")
    with pytest.raises(ScenarioError, match="circular"):
        load_scenario(tmp_path / "a.yaml")


def test_cli_validate_prints_the_message_without_a_traceback(tmp_path):
    path = write(tmp_path, "name: x\ndata: {episodes: -1, polcy: {}}\n")
    res = subprocess.run([sys.executable, "-m", "bench_critic.cli", "validate", str(path)],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "data.episodes" in res.stderr and "data.polcy: unknown field" in res.stderr
    ok = subprocess.run([sys.executable, "-m", "bench_critic.cli", "validate", str(SCENARIOS / "horseshoe.yaml")],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "[padded, quick]: ok" in ok.stdout and "[rigid-palm, paper]: ok" in ok.stdout


@pytest.mark.parametrize("text, field", [
    ("name: x\ndata: {episodes: '40'}\n", "data.episodes"),
    ("name: x\ndata: {max_steps: 12.5}\n", "data.max_steps"),
    ("name: x\nseed: true\n", "seed"),
    ("name: x\nhand: {variation: {enabled: 'yes'}}\n", "hand.variation.enabled"),
])
def test_values_are_not_coerced_silently(tmp_path, text, field):
    with pytest.raises(ScenarioError, match=rf"\n  {field}: "):
        load_scenario(write(tmp_path, text))


def test_a_key_given_twice_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="duplicate key 'seed'"):
        load_scenario(write(tmp_path, "name: x\nseed: 1\nseed: 2\n"))


def test_a_binary_file_is_refused_clearly(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(b"name: x\n\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="not a UTF-8 text file"):
        load_scenario(path)


def test_cli_validate_reports_every_bad_file(tmp_path):
    a = write(tmp_path, "name: a\nseed: -1\n", "a.yaml")
    b = write(tmp_path, "name: b\nhand: {gasp: {}}\n", "b.yaml")
    res = subprocess.run([sys.executable, "-m", "bench_critic.cli", "validate", str(a), str(b)],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert f"{a}" in res.stderr and f"{b}" in res.stderr and "hand.gasp: unknown field" in res.stderr


def test_the_duration_match_study_uses_one_hold_distribution_everywhere():
    sc = load_scenario(SCENARIOS / "duration_match.yaml", "default")
    holds = tuple(sc.data.policy.hold_steps)
    assert tuple(sc.planning.planner.duration) == holds == tuple(sc.critics.n_range) == (5, 30)
    assert sc.critics.windows == "held"
    assert load_scenario(SCENARIOS / "horseshoe.yaml", "default").critics.windows == "all"  # the paper's


AUTHORS = {"name": "AUTHORS", "cost": {"name": "length_plus_critic"}, "critic": "H-CRITIC-A",
           "planner": {"duration": [10, 30]}}


def test_a_variant_may_override_planner_settings_for_its_own_plans():
    base = load_scenario(SCENARIOS / "horseshoe.yaml", "quick")
    sc = load_scenario(SCENARIOS / "horseshoe.yaml", "quick",
                       overrides={"planning": {"variants": ["STANDARD", "H-CRITIC", AUTHORS]}})
    cfg = sc.planning
    assert cfg.planner_for("AUTHORS").duration == (10, 30)
    assert cfg.planner_for("AUTHORS").iterations == cfg.planner.iterations  # the rest is the scenario's
    assert cfg.planner_for("STANDARD") is cfg.planner and cfg.planner.duration == base.planning.planner.duration
    # In the resolved form only the overriding variant spells its planner out: the others read as before.
    variants = sc.model_dump(mode="json")["planning"]["variants"]
    assert variants[:2] == ["STANDARD", "H-CRITIC"] and variants[2]["planner"] == {"duration": [10, 30]}
    plain = load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides={"planning": {"variants": [
        {"name": "H-CRITIC-SUM", "cost": {"name": "accumulated"}, "critic": "H-CRITIC"}]}})
    assert "planner" not in plain.model_dump(mode="json")["planning"]["variants"][0]


@pytest.mark.parametrize("planner, message", [
    ({"duration": [30, 10]}, "variant 'AUTHORS': planner.(settings): Value error, duration must be (low, high)"),
    ({"durations": [10, 30]}, "variant 'AUTHORS': planner.durations: Extra inputs are not permitted"),
    ({"name": "ompl-rrt"}, "variant 'AUTHORS': planner.name: a variant plans with the scenario's planner ('tree')"),
])
def test_a_variants_bad_planner_overrides_are_refused_naming_the_variant(planner, message):
    with pytest.raises(ScenarioError) as err:
        load_scenario(SCENARIOS / "horseshoe.yaml", "quick",
                      overrides={"planning": {"variants": [{**AUTHORS, "planner": planner}]}})
    assert "horseshoe.yaml" in str(err.value) and message in str(err.value), str(err.value)
