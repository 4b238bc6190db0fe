"""Scenario kinds: one module per kind, each registering its ``run`` and report builder in ``KINDS``.

Each kind's ``run(scenario, run_dir, cache_root, executor, progress)`` does its stages and writes its
tables and report into the run directory; its report builder rebuilds the report from those tables.
``sections`` name the study sections of a scenario that kind reads (and needs); no other kind may have them.
``check(scenario, dataset)``, where a kind has one, raises when the scenario asks for something its collected
data cannot hold (a goal outside the workspace): ``bench-critic run`` calls it after the collection and before
a run directory exists or any model is trained. ``record(run_dir)``, where a kind logs a Rerun recording,
rewrites it from the stored tables (``bench-critic report --recording``) and returns its size in bytes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from bench_critic.registry import Registry


@dataclass(frozen=True)
class Kind:
    run: Callable
    report: Callable
    sections: tuple[str, ...] = ()
    check: Callable | None = None
    record: Callable | None = None


KINDS: Registry[Kind] = Registry("scenario kind", builtins=tuple(
    f"bench_critic.experiments.{m}" for m in ("collect", "model_sweep", "critic_sweep", "action_changes",
                                               "critic_map", "planning", "plan_ranking")))


def get_kind(name: str) -> Kind:
    """The experiment kind registered as ``name``."""
    return KINDS.get(name)


def study_sections() -> dict[str, tuple[str, ...]]:
    """The study sections each registered kind reads, by kind."""
    return {e.name: e.obj.sections for e in KINDS.entries()}
