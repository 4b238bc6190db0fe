from pathlib import Path

import pytest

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
