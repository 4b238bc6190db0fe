"""One module per scenario kind; the registry maps a kind to its ``run`` and report builder.

Each kind's ``run(scenario, run_dir, cache_root, executor, progress)`` does its stages and writes its
tables and report into the run directory; its report builder rebuilds the report from those tables.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Kind:
    run: Callable
    report: Callable


def _collect_kind() -> Kind:
    from bench_critic.experiments import collect

    return Kind(collect.run, collect.report)


def _model_sweep_kind() -> Kind:
    from bench_critic.experiments import model_sweep
    from bench_critic.reports.model_sweep import write_model_sweep_report

    return Kind(model_sweep.run, write_model_sweep_report)


def _critic_sweep_kind() -> Kind:
    from bench_critic.experiments import critic_sweep
    from bench_critic.reports.critics import write_critic_sweep_report

    return Kind(critic_sweep.run, write_critic_sweep_report)


def _action_changes_kind() -> Kind:
    from bench_critic.experiments import action_changes
    from bench_critic.reports.critics import write_action_changes_report

    return Kind(action_changes.run, write_action_changes_report)


def _critic_map_kind() -> Kind:
    from bench_critic.experiments import critic_map
    from bench_critic.reports.critics import write_critic_map_report

    return Kind(critic_map.run, write_critic_map_report)


def _planning_kind() -> Kind:
    from bench_critic.experiments import planning

    return Kind(planning.run, planning.report)


REGISTRY: dict[str, Callable[[], Kind]] = {
    "collect": _collect_kind,
    "model_data_sweep": _model_sweep_kind,
    "critic_data_sweep": _critic_sweep_kind,
    "action_changes": _action_changes_kind,
    "critic_map": _critic_map_kind,
    "planning": _planning_kind,
}


def get_kind(name: str) -> Kind:
    """The experiment kind registered as ``name``."""
    try:
        return REGISTRY[name]()
    except KeyError:
        raise ValueError(f"unknown scenario kind {name!r}; expected one of {', '.join(REGISTRY)}") from None
