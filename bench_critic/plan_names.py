"""The planning names that stored results carry: a plan's status, the baseline variant and what a shorthand
variant stands for, the default planner.

The planners and the schema (``planning/``) write them; the reports read them back from stored tables and
manifests and import no planning module (reports read stored results only), so they are spelled here, below both.
"""

from __future__ import annotations

PLAN_STATUSES = ("solved", "no_solution")
"""A plan's ``status`` (:class:`bench_critic.planning.planner.Plan`, the plans table)."""
SOLVED, NO_SOLUTION = PLAN_STATUSES

STANDARD = "STANDARD"
"""The baseline variant every report compares with: the path-length cost, no critic."""
SHORT_COSTS = {"baseline": "path_length", "critic": "moving_average"}
"""The costs of the shorthand variants: STANDARD's, and that of a variant named by a critic's name (the paper's
moving average of its predicted error)."""

DEFAULT_PLANNER = "tree"
"""The planner of a scenario that names none (and of the runs made before there was a choice)."""


def shorthand(name: str) -> dict:
    """The variant the shorthand ``name`` stands for: STANDARD's, or the moving average on the critic ``name``
    (whether such a critic is registered is the schema's check, ``planning/variants.py``)."""
    if name == STANDARD:
        return {"name": name, "cost": {"name": SHORT_COSTS["baseline"]}, "critic": None}
    return {"name": name, "cost": {"name": SHORT_COSTS["critic"]}, "critic": name}
