"""The paper's own per-plan results, re-analysed: a strict parser of the authors' result files, unpaired two-arm
statistics over plans (bootstrap interval of a difference, permutation p, TOST, power, a verdict); the study's
report is :mod:`bench_critic.reports.paper_anchor_report`.

A result file holds one line per plan, ``<name>: <% not failed>, <% reached>``, each percentage over that
plan's rollouts. The rollouts of one plan share its path, so they are clustered: the plan is the unit here,
and a plan's value is its "% reached". The unpaired functions (``unpaired_difference``,
``permutation_p_unpaired``, ``tost_welch``, ``permutation_power``, ``plans_needed``, ``verdict``) take two
arrays of per-unit values and know nothing about the paper; paired data go to
:func:`bench_critic.reports.intervals.paired_difference`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy import stats

from bench_critic.reports.intervals import bootstrap_mean_ci, intra_cluster_correlation, wilson_ci

_NUMBER = r"\d+(?:\.\d+)?"
_LINE = re.compile(rf"^(?P<name>[A-Za-z0-9_]+): (?P<not_failed>{_NUMBER}), (?P<reached>{_NUMBER})$")
_GOAL_RUN = re.compile(r"_goal(?P<goal>\d+)_run(?P<run>\d+)_plan$")
VERDICTS = ("better", "worse", "equivalent", "undecided")


@dataclass(frozen=True)
class PlanResult:
    """One line of a result file: a plan and its two percentages over its rollouts."""

    file: str
    line: int  # 1-based line number in ``file``
    name: str
    goal: int
    run: int
    not_failed_pct: float
    reached_pct: float


def parse_results(text: str, file: str, prefix: str | None = "") -> list[PlanResult]:
    """The plans of one result file's ``text``; ``ValueError`` naming ``file`` and the line at the first fault.

    Every line must read ``<name>_goal<k>_run<r>_plan: <pct>, <pct>`` with both percentages in [0, 100]; only
    the final newline may leave an empty line; a name may appear once. ``prefix``: each name must start with
    it ("" means the file's stem, None no check), so a file of one arm holding another arm's plan is refused.
    An empty file gives no plans.
    """
    if prefix == "":
        prefix = Path(file).stem
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    plans: list[PlanResult] = []
    seen: dict[str, int] = {}
    for number, raw in enumerate(lines, start=1):
        where = f"{file}, line {number}"
        m = _LINE.match(raw.rstrip("\r"))
        if m is None:
            raise ValueError(f"{where}: expected '<name>: <% not failed>, <% reached>', got {raw!r}")
        name = m["name"]
        g = _GOAL_RUN.search(name)
        if g is None:
            raise ValueError(f"{where}: plan name {name!r} does not end in '_goal<k>_run<r>_plan'")
        if prefix is not None and not name.startswith(prefix):
            raise ValueError(f"{where}: plan name {name!r} does not start with {prefix!r}")
        if name in seen:
            raise ValueError(f"{where}: plan {name!r} already given on line {seen[name]}")
        seen[name] = number
        not_failed, reached = float(m["not_failed"]), float(m["reached"])
        for label, value in (("% not failed", not_failed), ("% reached", reached)):
            if not 0 <= value <= 100:
                raise ValueError(f"{where}: {label} {value} is outside [0, 100]")
        plans.append(PlanResult(file, number, name, int(g["goal"]), int(g["run"]), not_failed, reached))
    return plans


def read_results(path: str | Path, prefix: str | None = "") -> list[PlanResult]:
    """:func:`parse_results` of the file at ``path`` (named by its path in errors)."""
    return parse_results(Path(path).read_text(encoding="utf-8"), str(path), prefix)


def _values(x) -> np.ndarray:
    v = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(v)):
        raise ValueError("values must be finite")
    return v


def arm_summary(reached_pct, rollouts_per_plan: int | None = 10, level: float = 0.95, seed: int = 0) -> dict:
    """One arm: ``n_plans``, ``mean`` success (%) with a percentile bootstrap over plans (``ci_low/high``).

    With ``rollouts_per_plan`` (the count behind each percentage) the rollouts are rebuilt as successes and
    failures to show what treating them as independent would claim: ``wilson_low/high`` (too narrow, the
    rollouts of a plan are clustered), the intra-plan correlation ``icc``, the ``design_effect`` and the
    ``effective_n`` rollouts they weigh like. These are NaN where a percentage is not a whole number of
    rollouts.
    """
    v = _values(reached_pct)
    mean, lo, hi, n = bootstrap_mean_ci(v, level=level, resamples=4000, seed=seed)
    out = {"n_plans": n, "mean": mean, "ci_low": lo, "ci_high": hi, "n_rollouts": float("nan"),
           "wilson_low": float("nan"), "wilson_high": float("nan"), "icc": float("nan"),
           "design_effect": float("nan"), "effective_n": float("nan")}
    if rollouts_per_plan:
        k = v * rollouts_per_plan / 100
        if np.allclose(k, np.round(k)):
            k = np.round(k).astype(int)
            success = np.concatenate([np.r_[np.ones(s), np.zeros(rollouts_per_plan - s)] for s in k])
            plan = np.repeat(np.arange(len(k)), rollouts_per_plan)
            _, w_lo, w_hi = wilson_ci(int(k.sum()), len(success), level)
            icc = intra_cluster_correlation(success, plan)
            out.update(n_rollouts=len(success), wilson_low=100 * w_lo, wilson_high=100 * w_hi, icc=icc["icc"],
                       design_effect=icc["design_effect"], effective_n=icc["effective_n"])
    return out


def unpaired_difference(a, b, level: float = 0.95, resamples: int = 4000, seed: int = 0) -> tuple[float, float, float]:
    """(mean(a) - mean(b), low, high): percentile bootstrap resampling each group's units within the group."""
    a, b = _values(a), _values(b)
    if len(a) < 2 or len(b) < 2:
        return float(a.mean() - b.mean()) if len(a) and len(b) else float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boot = (a[rng.integers(0, len(a), (resamples, len(a)))].mean(axis=1)
            - b[rng.integers(0, len(b), (resamples, len(b)))].mean(axis=1))
    lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return float(a.mean() - b.mean()), float(lo), float(hi)


def _split_matrix(n_a: int, n_b: int, max_exact: int, resamples: int, rng) -> tuple[np.ndarray, bool]:
    """Rows mark which of the n_a + n_b pooled units go to group a: every split (exact) or random ones."""
    n = n_a + n_b
    if math.comb(n, n_a) <= max_exact:
        idx = np.array(list(combinations(range(n), n_a)), dtype=np.intp).reshape(-1, n_a)
        mask = np.zeros((len(idx), n))
        np.put_along_axis(mask, idx, 1.0, axis=1)
        return mask, True
    mask = np.zeros((resamples, n))
    mask[:, :n_a] = 1.0
    return rng.permuted(mask, axis=1), False


def _p_from_sums(mask: np.ndarray, pooled: np.ndarray, n_a: int, n_b: int, exact: bool) -> np.ndarray:
    """Two-sided permutation p of each column of ``pooled`` (n x m), its first n_a rows being group a."""
    total = pooled.sum(axis=0)
    sum_a = mask @ pooled
    diffs = np.abs(sum_a / n_a - (total - sum_a) / n_b)
    observed = np.abs(pooled[:n_a].mean(axis=0) - pooled[n_a:].mean(axis=0))
    hits = (diffs >= observed - 1e-9 * (1 + np.abs(pooled).max(axis=0))).sum(axis=0)
    return hits / len(mask) if exact else (hits + 1) / (len(mask) + 1)


def permutation_p_unpaired(a, b, max_exact: int = 200_000, resamples: int = 20_000, seed: int = 0) -> tuple[float, str]:
    """(p, method): two-sided permutation p-value of the difference of means of two independent groups.

    Every split of the pooled units into groups of the two sizes is enumerated when there are at most
    ``max_exact`` of them (method "exact", p = share of splits at least as extreme, the observed one
    included); otherwise ``resamples`` seeded random splits (method "monte carlo", p = (hits + 1) / (R + 1)).
    """
    a, b = _values(a), _values(b)
    if not len(a) or not len(b):
        return float("nan"), "none"
    mask, exact = _split_matrix(len(a), len(b), max_exact, resamples, np.random.default_rng(seed))
    p = _p_from_sums(mask, np.concatenate([a, b])[:, None], len(a), len(b), exact)
    return float(p[0]), "exact" if exact else "monte carlo"


def tost_welch(a, b, margin: float, alpha: float = 0.05) -> dict:
    """Two one-sided Welch t tests that mean(a) - mean(b) lies within (-margin, margin) (Schuirmann's TOST).

    Returns ``p`` (the larger one-sided p), ``ci_low/high`` (the 1 - 2 alpha Welch interval of the
    difference: equivalence is shown exactly when it lies inside the margins), ``df`` and ``equivalent``
    (p < alpha). With no spread in either group the difference is known exactly.
    """
    a, b = _values(a), _values(b)
    diff = float(a.mean() - b.mean())
    out = {"diff": diff, "margin": float(margin), "p": float("nan"), "ci_low": float("nan"),
           "ci_high": float("nan"), "df": float("nan"), "equivalent": False}
    if len(a) < 2 or len(b) < 2:
        return out
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = math.sqrt(va + vb)
    if se == 0:
        inside = -margin < diff < margin
        out.update(p=0.0 if inside else 1.0, ci_low=diff, ci_high=diff, equivalent=inside)
        return out
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    p_low = float(stats.t.sf((diff + margin) / se, df))  # H0: diff <= -margin
    p_high = float(stats.t.cdf((diff - margin) / se, df))  # H0: diff >= +margin
    half = float(stats.t.ppf(1 - alpha, df) * se)
    p = max(p_low, p_high)
    out.update(p=p, ci_low=diff - half, ci_high=diff + half, df=float(df), equivalent=bool(p < alpha))
    return out


def permutation_power(a, b, n_a: int | None = None, n_b: int | None = None, alpha: float = 0.05,
                      sims: int = 2000, max_exact: int = 20_000, perms: int = 999, seed: int = 0) -> float:
    """Chance that :func:`permutation_p_unpaired` rejects at ``alpha`` when ``n_a`` and ``n_b`` units (default:
    the groups' own sizes) are drawn with replacement from ``a`` and ``b``: the power at the observed effect,
    with the observed spread. Each simulated test enumerates every split when at most ``max_exact`` exist,
    else uses ``perms`` random splits (the same ones for every simulated data set)."""
    a, b = _values(a), _values(b)
    n_a, n_b = n_a or len(a), n_b or len(b)
    rng = np.random.default_rng(seed)
    mask, exact = _split_matrix(n_a, n_b, max_exact, perms, rng)
    rejected = 0
    chunk = max(1, int(4e6 // len(mask)))
    for start in range(0, sims, chunk):
        m = min(chunk, sims - start)
        pooled = np.vstack([a[rng.integers(0, len(a), (n_a, m))], b[rng.integers(0, len(b), (n_b, m))]])
        rejected += int((_p_from_sums(mask, pooled, n_a, n_b, exact) <= alpha).sum())
    return rejected / sims


def plans_needed(a, b, power: float = 0.8, alpha: float = 0.05, max_n: int = 1000, sims: int = 1000,
                 seed: int = 0) -> int | None:
    """The fewest units per group (equal groups) at which :func:`permutation_power` reaches ``power`` at the
    observed effect and spread; None when even ``max_n`` per group does not (or the means are equal).
    A search by doubling then bisection, each size simulated with the same seed."""
    a, b = _values(a), _values(b)
    if a.mean() == b.mean():
        return None

    def enough(n: int) -> bool:
        return permutation_power(a, b, n, n, alpha, sims=sims, seed=seed) >= power

    lo, hi = 1, 2
    while not enough(hi):
        lo, hi = hi, 2 * hi
        if hi > max_n:
            return max_n if enough(max_n) else None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if enough(mid) else (mid, hi)
    return hi


def plans_needed_normal(a, b, power: float = 0.8, alpha: float = 0.05) -> float:
    """The normal-approximation units per group for a two-sided test at ``alpha`` with ``power`` against the
    observed difference, from the pooled spread (a check on :func:`plans_needed`); NaN if the means are equal."""
    a, b = _values(a), _values(b)
    diff = a.mean() - b.mean()
    var = (a.var(ddof=1) + b.var(ddof=1)) / 2
    if diff == 0 or not np.isfinite(var):
        return float("nan")
    z = stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)
    return float(max(2, math.ceil(2 * z * z * var / diff**2)))


def verdict(diff: float, p: float, equivalent: bool, alpha: float = 0.05) -> str:
    """One of ``VERDICTS``: "better" / "worse" when the difference test rejects at ``alpha`` (by the sign of
    ``diff``, a - b), else "equivalent" when the equivalence test showed it, else "undecided"."""
    if np.isfinite(p) and p < alpha:
        return "better" if diff > 0 else "worse"
    return "equivalent" if equivalent else "undecided"


def compare_arms(a, b, margin: float = 10.0, alpha: float = 0.05, seed: int = 0, power: float = 0.8) -> dict:
    """Everything the report says about ``a`` against ``b`` (independent units, a - b)."""
    diff, lo, hi = unpaired_difference(a, b, seed=seed)
    p, method = permutation_p_unpaired(a, b, seed=seed)
    tost = tost_welch(a, b, margin, alpha)
    needed = plans_needed(a, b, power, alpha, seed=seed)
    return {"n_a": len(_values(a)), "n_b": len(_values(b)), "diff": diff, "ci_low": lo, "ci_high": hi,
            "p": p, "p_method": method, "tost_p": tost["p"], "tost_ci_low": tost["ci_low"],
            "tost_ci_high": tost["ci_high"], "equivalent": tost["equivalent"], "margin": margin,
            "power": permutation_power(a, b, alpha=alpha, seed=seed), "plans_needed": needed,
            "plans_needed_normal": plans_needed_normal(a, b, power, alpha),
            "verdict": verdict(diff, p, tost["equivalent"], alpha)}
