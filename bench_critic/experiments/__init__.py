"""Scenario kinds: one module per kind, holding its ``run`` and report builder, registered in ``KINDS`` here.

Each kind's ``run(scenario, run_dir, cache_root, executor, progress)`` does its stages and writes its
tables and report into the run directory; its report builder rebuilds the report from those tables.
``sections`` name the study sections of a scenario that kind reads (and needs); no other kind may have them.
``check(scenario, dataset)``, where a kind has one, raises when the scenario asks for something its collected
data cannot hold (a goal outside the workspace): ``bench-critic run`` calls it after the collection and before
a run directory exists or any model is trained. ``record(run_dir)``, where a kind logs a Rerun recording,
rewrites it from the stored tables (``bench-critic report --recording``) and returns its size in bytes.
``trim(run_dir)``, where a kind has one, cuts a copy made with ``bench-critic report --out`` (what ``results/``
commits) down to the tables its report reads, saying so in the copy's manifest.

The built-in kinds are registered below by reference (:class:`~bench_critic.registry.Lazy`): validating a scenario
reads a kind's name and sections without importing its module, which is imported when the kind first runs or
reports. A plugin may register a ``Kind`` of its own functions, or of references to them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from bench_critic.registry import Lazy, Registry


@dataclass(frozen=True)
class Kind:
    run: Callable
    report: Callable
    sections: tuple[str, ...] = ()
    check: Callable | None = None
    record: Callable | None = None
    rolls_out: bool = False  # runs plans on the hand itself: refuses a recorded system (``data.recorded``)
    trim: Callable | None = None


KINDS: Registry[Kind] = Registry("scenario kind")


def _builtin(module: str, sections: tuple[str, ...] = (), check: str | None = None, record: str | None = None,
             rolls_out: bool = False, trim: str | None = None) -> Kind:
    """A built-in kind: ``run`` and ``report`` of ``bench_critic.experiments.<module>``, and the ``check``,
    ``record`` and ``trim`` named ``"<module>:<function>"`` where it has them; each imported when first called."""

    def ref(name: str | None) -> Lazy | None:
        return None if name is None else Lazy(f"{__name__}.{name}")

    return Kind(ref(f"{module}:run"), ref(f"{module}:report"), sections, ref(check), ref(record), rolls_out,
                ref(trim))


KINDS.register("collect", _builtin("collect"),
               summary="collect (or load) the random-action data: summary, workspace, instrument")
KINDS.register("model_data_sweep", _builtin("model_sweep", ("model_sweep",)),
               summary="model error vs training-data fraction (paper Fig. 2a)")
KINDS.register("critic_data_sweep", _builtin("critic_sweep", ("critic_sweep",)),
               summary="critic error vs critic-data fraction, calibration (paper Fig. 3)")
KINDS.register("action_changes", _builtin("action_changes"),
               summary="model error vs the number of past and future action changes (paper Fig. 2b)")
KINDS.register("critic_map", _builtin("critic_map", ("critic_map",)),
               summary="a critic's error over the workspace by action direction (paper Fig. 5)")
KINDS.register("planning", _builtin("planning", ("planning",), check="planning:check", record="planning:record",
                                    rolls_out=True, trim="planning:trim"),
               summary="plan with every variant and roll each plan out (paper Fig. 4, Table I)")
KINDS.register("plan_ranking", _builtin("plan_ranking", ("planning", "ranking"), check="planning:check",
                                        record="planning:record", rolls_out=True),
               summary="score many plans with every critic, roll them out: how well each ranks them")


def get_kind(name: str) -> Kind:
    """The experiment kind registered as ``name``."""
    return KINDS.get(name)


def study_sections() -> dict[str, tuple[str, ...]]:
    """The study sections each registered kind reads, by kind."""
    return {e.name: e.obj.sections for e in KINDS.entries()}
