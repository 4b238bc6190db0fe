"""Extension points: a critic and a cost added by one plugin module (tests/toy_components.py) are listed,
validate in a scenario, and plan end to end; registry errors name what is registered."""

from __future__ import annotations

import pickle
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from bench_critic.cli import main
from bench_critic.config_base import Strict
from bench_critic.critics.registry import CRITICS
from bench_critic.planning.costs import path_length_mm
from bench_critic.planning.interfaces import COSTS, PLANNERS, Branch, make_cost
from bench_critic.registry import PLUGINS_ENV, Lazy, Registry, RegistryError, load_plugins, unload_plugin
from bench_critic.scenario import ScenarioError, load_scenario
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS, run_in_pool, suite_quick
from test_cli_collect import bench_critic

TOY = "toy_components"
VARIANTS = ["STANDARD", "TOY", {"name": "STEPS", "cost": {"name": "toy_steps", "weight": 2.0}}]


@pytest.fixture
def toy_plugin(monkeypatch):
    monkeypatch.setenv(PLUGINS_ENV, TOY)
    assert load_plugins() == [TOY]
    yield
    unload_plugin(TOY)


def toy_scenario(**planning):
    return suite_quick({
        "planning": {"variants": VARIANTS, **planning}, "critics": {"options": {"TOY": {"mm_per_step": 0.1}}}})


def test_a_plugin_module_adds_a_critic_and_a_cost_to_bench_critic_list(toy_plugin, capsys, monkeypatch):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "TOY" in out and "ToyOptions" in out and "toy_steps" in out and "StepsConfig" in out
    monkeypatch.delenv(PLUGINS_ENV)
    unload_plugin(TOY)
    assert "TOY" not in CRITICS and "toy_steps" not in COSTS


def test_the_plugin_option_of_the_cli_loads_a_module(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(Path(__file__).parent))  # where the plugin module lives
    res = bench_critic("--plugin", TOY, "list", "--scenarios-dir", str(SCENARIOS), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "toy: error proportional to the steps held" in res.stdout
    res = bench_critic("--plugin", "no_such_module_here", "list", cwd=tmp_path)
    assert res.returncode == 2 and "cannot import plugin module 'no_such_module_here'" in res.stderr


def test_plugin_components_validate_in_a_scenario_with_their_settings(toy_plugin):
    sc = toy_scenario()
    toy, steps = sc.planning.variants[1], sc.planning.variants[2]
    assert (toy.critic, toy.cost.name) == ("TOY", "moving_average")
    assert (steps.critic, steps.cost.name, steps.cost.weight) == (None, "toy_steps", 2.0)
    assert type(sc.critics.options["TOY"]).__name__ == "ToyOptions" and sc.critics.options["TOY"].mm_per_step == 0.1
    # The resolved form keeps shorthands short and round-trips to the same scenario.
    dumped = sc.model_dump(mode="json")
    assert dumped["planning"]["variants"] == ["STANDARD", "TOY", {"name": "STEPS", "critic": None,
                                                                   "cost": {"name": "toy_steps", "weight": 2.0}}]
    assert type(sc).model_validate(dumped).digest() == sc.digest()


@pytest.mark.parametrize("overrides, message", [
    ({"critics": {"options": {"TOY": {"mm_per_step": -1.0}}}}, "mm_per_step"),
    ({"critics": {"options": {"TOY": {"mm_per_stp": 1.0}}}}, "mm_per_stp"),
    ({"critics": {"options": {"NOPE": {}}}}, "unknown critic 'NOPE'; expected one of CRITIC, H-CRITIC"),
    ({"critics": {"options": {"TOY": "fast"}}}, "options.TOY: expected a mapping of the critic's settings"),
    ({"planning": {"variants": ["STANDARD", {"name": "S2", "cost": {"name": "toy_steps", "wieght": 2}}]}},
     "wieght"),
    ({"planning": {"variants": ["STANDARD", {"name": "S3", "cost": {"name": "toy_steps"}, "critic": "TOY"}]}},
     "the 'toy_steps' cost takes no critic"),
    ({"planning": {"variants": ["STANDARD", {"name": "M", "cost": {"name": "moving_average"}}]}},
     "the 'moving_average' cost needs a critic"),
    ({"planning": {"variants": ["STANDARD", "TOYY"]}}, "unknown variant 'TOYY'"),
    ({"planning": {"planner": {"name": "rrt"}}}, "unknown planner 'rrt'; expected one of tree"),
    ({"execution": {"executor": "slurm"}}, "unknown executor 'slurm'; expected one of local, ray"),
    ({"kind": "plannning"}, "unknown scenario kind 'plannning'"),
])
def test_bad_component_settings_are_refused_with_the_file_and_field(toy_plugin, overrides, message):
    with pytest.raises(ScenarioError) as err:
        load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides=overrides)
    text = str(err.value)
    assert "horseshoe.yaml" in text and message in text, text


def test_toy_critic_and_cost_plan_and_roll_out_end_to_end(toy_plugin, quick_cache, quick_data, tmp_path):
    """Spawned workers import the plugin too (from the environment); the plans' costs follow the toy rules."""
    # An open goal 5 mm towards the palm from the grasp (the padded hand's at (0, -100) mm).
    goal = {"center": [0.0, -95.0], "radius": 1.5, "success_radius": 4.0}
    sc = toy_scenario(seeds=1, rollouts=2, goals=[goal], planner={"iterations": 600})
    run_in_pool(sc, tmp_path / "run", quick_cache)
    plans = read_table(tmp_path / "run" / "plans").set_index("variant")
    assert list(plans.index) == ["STANDARD", "TOY", "STEPS"]
    assert (plans["status"] == "solved").all(), plans["status"]
    # TOY: the moving average of 0.1 mm per held step over the segments; STEPS: 2 per control step.
    toy, steps = plans.loc["TOY"], plans.loc["STEPS"]
    assert toy["cost"] == pytest.approx(0.1 * toy["planned_steps"] / toy["segments"])
    assert steps["cost"] == pytest.approx(2.0 * steps["planned_steps"])
    assert len(read_table(tmp_path / "run" / "rollouts")) == 3 * 2


def test_registry_errors_and_duplicates():
    reg: Registry[int] = Registry("widget")
    reg.register("a", 1)
    with pytest.raises(RegistryError, match="widget 'a' is already registered"):
        reg.register("a", 2)
    with pytest.raises(RegistryError, match="unknown widget 'b'; expected one of a"):
        reg.get("b")
    assert reg.register("a", 3, replace=True) == 3 and reg.get("a") == 3 and list(reg) == ["a"]


@pytest.mark.parametrize("name", COSTS.names())
def test_every_registered_cost_keeps_its_contract(name):
    """Edge values are finite and non-negative, the heuristic is 0 at the goal and never negative, and a cost that
    says it is monotone never lowers a node's cost (one that says it is not, can)."""
    cls = COSTS.get(name)
    critic = _ConstantCritic() if cls.needs_critic else None
    cost = make_cost(name, critic, 4)
    rng = np.random.default_rng(0)
    states, actions = rng.normal(size=(16, 4)), rng.uniform(-1, 1, size=(16, 2))
    durations = rng.integers(1, 11, size=16)
    trajectories = [np.cumsum(np.vstack([s, np.repeat(a[None], d, 0) @ np.eye(2, 4)]), axis=0)
                    for s, a, d in zip(states, actions, durations, strict=True)]
    histories = rng.uniform(-1, 1, size=(16, 4, 2))
    edge = np.asarray(cost.edge(states, actions, durations, histories, trajectories))
    assert edge.shape == (16,) and np.isfinite(edge).all() and (edge >= 0).all()
    parent = Branch(rng.integers(1, 20, size=16), rng.integers(20, 200, size=16), rng.uniform(5, 50, size=16))
    edges = Branch(np.ones(16, dtype=int), durations, [path_length_mm(t) for t in trajectories])
    parent_cost = rng.uniform(0, 5, size=16)
    child = np.asarray(cost.accumulate(parent_cost, edge, parent, edges))
    assert np.isfinite(child).all()
    lowered = np.asarray(cost.accumulate(parent_cost, np.zeros(16), parent, edges)) < parent_cost - 1e-12
    assert lowered.any() != cost.monotone
    h = np.asarray(cost.heuristic(np.array([0.0, 1.0, 5.0])))
    assert h[0] == 0 and (h >= 0).all()


def test_the_shipped_planner_is_registered_with_its_settings():
    assert "tree" in PLANNERS and PLANNERS.entry("tree").config.__name__ == "TreePlannerConfig"


class _ConstantCritic:
    with_history = True

    def predict(self, queries):
        return np.full(len(queries), 0.5)


def test_the_order_of_names_follows_the_builtins_not_the_import_order(monkeypatch):
    """Built-in modules imported in another order (b before a, a plugin between) still list as declared."""
    reg: Registry = Registry("widget", builtins=("toy_mod_a", "toy_mod_b"))

    def component(module: str):
        def f():
            return None

        f.__module__ = module
        return f

    for name, module in (("b1", "toy_mod_b"), ("x", "toy_plugin"), ("a1", "toy_mod_a"), ("b2", "toy_mod_b"),
                         ("a2", "toy_mod_a")):
        monkeypatch.setitem(sys.modules, module, types.ModuleType(module))  # "imported": nothing left to load
        reg.register(name, component(module))
    assert reg.names() == ("a1", "a2", "b1", "b2", "x")


class WidgetConfig(Strict):
    name: str
    weight: float = 1.0


def test_a_component_registered_by_reference_is_described_without_importing_it(tmp_path, monkeypatch):
    (tmp_path / "toy_lazy_widgets.py").write_text("def make():\n    return 42\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg: Registry = Registry("widget")
    reg.register("eager", lambda: 1, summary="made in place")
    reg.register("w", Lazy("toy_lazy_widgets:make"), config=WidgetConfig, summary="a widget made elsewhere")
    assert reg.names() == ("eager", "w") and "w" in reg
    entry = reg.entry("w")
    assert (entry.summary, entry.module, entry.config) == ("a widget made elsewhere", "toy_lazy_widgets", WidgetConfig)
    assert reg.validate_config({"name": "w", "weight": 2.0}).weight == 2.0
    assert "toy_lazy_widgets" not in sys.modules  # described, listed and validated: not imported
    assert entry.target() == 42 and "toy_lazy_widgets" in sys.modules  # called: imported now
    assert reg.get("w") is sys.modules["toy_lazy_widgets"].make
    monkeypatch.delitem(sys.modules, "toy_lazy_widgets")


def test_a_reference_is_module_colon_name_and_needs_a_summary():
    reg: Registry = Registry("widget")
    with pytest.raises(RegistryError, match="'module:attr'"):
        Lazy("bench_critic.planning.costs.path_length_mm")
    with pytest.raises(RegistryError, match="needs a summary"):
        reg.register("w", Lazy("bench_critic.planning.costs:path_length_mm"))
    reg.register("w", Lazy("bench_critic.planning.costs:no_such_function"), summary="mistyped")
    with pytest.raises(RegistryError, match="bench_critic.planning.costs has no 'no_such_function'"):
        reg.get("w")
    assert pickle.loads(pickle.dumps(Lazy("bench_critic.planning.costs:path_length_mm")))([[0, 0], [3, 4]]) == 5
