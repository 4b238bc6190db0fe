"""Interval estimates for reports: t intervals of means over seeds, Wilson intervals of rates, bootstrap."""

from __future__ import annotations

import numpy as np
from scipy import stats

# Fewer clusters (episodes) than this give a cluster bootstrap no interval: resampling a handful of trajectories
# bounds nothing (the critics hold out two or three of the 16 real T42 recordings; the percentile interval over them
# missed its own estimate).
MIN_INTERVAL_EPISODES = 10

def _too_few(v: np.ndarray) -> tuple[float, float, float, int] | None:
    """(mean, NaN, NaN, n) when fewer than two values leave no interval to estimate, else None."""
    if len(v) >= 2:
        return None
    return (float(v.mean()) if len(v) else float("nan")), float("nan"), float("nan"), len(v)


def mean_ci(values, level: float = 0.95, lower: float | None = None) -> tuple[float, float, float, int]:
    """(mean, low, high, n) with a Student-t interval; the interval is NaN for n < 2.

    ``lower``: the quantity cannot fall below it (an error, a rate: 0). The interval is intersected with
    [lower, inf): the true mean lies there anyway, so the coverage is kept, and no error interval reads negative.
    """
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if (few := _too_few(v)) is not None:
        return few
    n, mean = len(v), float(v.mean())
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * v.std(ddof=1) / np.sqrt(n))
    low = mean - half if lower is None else max(lower, mean - half)
    return mean, low, mean + half, n


def wilson_ci(successes: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """(rate, low, high) of ``successes`` out of ``n`` with the Wilson score interval; NaNs when n == 0.

    The interval treats the ``n`` trials as independent; for rollouts of a few plans see ``bootstrap_mean_ci``
    with ``clusters``.
    """
    successes, n = int(successes), int(n)
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ValueError(f"wilson_ci: need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    low = 0.0 if successes == 0 else max(0.0, float(centre - half))  # exact at the edges, not 1 - 1e-16
    high = 1.0 if successes == n else min(1.0, float(centre + half))
    return p, low, high


def bootstrap_mean_ci(values, level: float = 0.95, resamples: int = 2000, seed: int = 0,
                      clusters=None) -> tuple[float, float, float, int]:
    """(mean, low, high, n): percentile bootstrap interval of the mean, seeded with ``default_rng(seed)``.

    Non-finite values are dropped (``n`` counts the finite ones); the interval is NaN for n < 2. With
    ``clusters`` (one label per value) whole clusters are resampled with replacement and the statistic is
    the mean of all values in the resampled clusters -- the interval to use for correlated values such as
    the rollouts of one plan; it is NaN when fewer than two clusters hold a finite value.
    """
    v = np.asarray(values, dtype=float).ravel()
    keep = np.isfinite(v)
    if clusters is not None:
        labels = np.asarray(clusters, dtype=object).ravel()
        if len(labels) != len(v):
            raise ValueError(f"bootstrap_mean_ci: {len(labels)} cluster labels for {len(v)} values")
        labels = labels[keep]
    v = v[keep]
    if (few := _too_few(v)) is not None:
        return few
    n, mean = len(v), float(v.mean())
    rng = np.random.default_rng(seed)
    if clusters is None:
        means = v[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    else:
        _, codes = np.unique(labels.astype(str), return_inverse=True)
        sums = np.bincount(codes, weights=v)
        counts = np.bincount(codes).astype(float)
        m = len(sums)
        if m < 2:
            return mean, float("nan"), float("nan"), n
        picks = rng.integers(0, m, size=(resamples, m))
        means = sums[picks].sum(axis=1) / counts[picks].sum(axis=1)
    alpha = 1 - level
    low, high = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return mean, float(low), float(high), n


def bca_interval(values: np.ndarray, boot_means: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """The bias-corrected and accelerated (BCa) bootstrap interval of the mean of ``values`` from its
    bootstrap replicates ``boot_means`` (Efron 1987; acceleration from the jackknife). Falls back to the
    percentile interval where the correction is undefined (all replicates on one side, or no spread)."""
    v = np.asarray(values, dtype=float)
    theta = float(v.mean())
    alpha = 1 - level
    share_below = (np.sum(boot_means < theta) + 0.5 * np.sum(boot_means == theta)) / len(boot_means)
    jack = (v.sum() - v) / (len(v) - 1)
    dev = jack.mean() - jack
    denom = 6.0 * float(np.sum(dev**2)) ** 1.5
    if not 0 < share_below < 1 or denom == 0:
        return tuple(float(q) for q in np.quantile(boot_means, [alpha / 2, 1 - alpha / 2]))
    z0 = stats.norm.ppf(share_below)
    acc = float(np.sum(dev**3)) / denom
    qs = []
    for z in (stats.norm.ppf(alpha / 2), stats.norm.ppf(1 - alpha / 2)):
        qs.append(float(stats.norm.cdf(z0 + (z0 + z) / (1 - acc * (z0 + z)))))
    return tuple(float(q) for q in np.quantile(boot_means, qs))


def intra_cluster_correlation(values, clusters) -> dict:
    """The ANOVA estimate of the intra-cluster correlation of ``values`` (e.g. the success of rollouts of one
    plan), the design effect 1 + (m - 1) ICC for the mean cluster size m, and the effective sample size
    n / design effect: how many independent values the correlated ones weigh like."""
    v = np.asarray(values, dtype=float)
    labels = np.asarray(clusters, dtype=object).astype(str)
    _, codes = np.unique(labels, return_inverse=True)
    k, n = int(codes.max()) + 1 if len(codes) else 0, len(v)
    out = {"n": n, "clusters": k, "icc": float("nan"), "design_effect": float("nan"), "effective_n": float("nan")}
    if k < 2 or n <= k:
        return out
    sizes = np.bincount(codes).astype(float)
    means = np.bincount(codes, weights=v) / sizes
    grand = v.mean()
    msb = float(np.sum(sizes * (means - grand) ** 2) / (k - 1))
    msw = float(np.sum((v - means[codes]) ** 2) / (n - k))
    m0 = (n - np.sum(sizes**2) / n) / (k - 1)
    if msb + (m0 - 1) * msw == 0:
        return out
    icc = (msb - msw) / (msb + (m0 - 1) * msw)
    icc = float(min(max(icc, 0.0), 1.0))
    effect = 1 + (sizes.mean() - 1) * icc
    out.update(icc=icc, design_effect=float(effect), effective_n=float(n / effect))
    return out


def paired_difference(a, b, level: float = 0.95, resamples: int = 4000, seed: int = 0,
                      exact_up_to: int = 16) -> dict:
    """The mean paired difference ``a - b`` with a BCa bootstrap interval over pairs and a two-sided sign-flip
    permutation p-value (exact for up to ``exact_up_to`` pairs, else ``resamples`` random flips).

    Pairs with a non-finite side are dropped. ``plans_for_power`` is the number of pairs a paired t test
    needs to detect a difference of this size at the two-sided 5 % level with 80 % power (from the
    observed spread of the differences); NaN where the difference is 0 or there are fewer than 2 pairs.
    """
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    if len(a) != len(b):
        raise ValueError(f"paired_difference: {len(a)} values against {len(b)}")
    d = (a - b)[np.isfinite(a) & np.isfinite(b)]
    n = len(d)
    out = {"n_pairs": n, "mean_diff": float(d.mean()) if n else float("nan"), "ci_low": float("nan"),
           "ci_high": float("nan"), "p_value": float("nan"), "plans_for_power": float("nan")}
    if n < 2:
        return out
    rng = np.random.default_rng(seed)
    boot = d[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    out["ci_low"], out["ci_high"] = bca_interval(d, boot, level)
    observed = abs(d.sum())
    if n <= exact_up_to:
        signs = 1 - 2 * ((np.arange(2**n)[:, None] >> np.arange(n)[None]) & 1)
    else:
        signs = rng.choice([-1.0, 1.0], size=(resamples, n))
    flipped = np.abs(signs @ d)
    out["p_value"] = float(np.mean(flipped >= observed - 1e-12))
    sd = float(d.std(ddof=1))
    if out["mean_diff"] != 0 and sd > 0:
        z = stats.norm.ppf(0.975) + stats.norm.ppf(0.8)
        out["plans_for_power"] = float(np.ceil((z * sd / abs(out["mean_diff"])) ** 2))
    elif out["mean_diff"] != 0:
        out["plans_for_power"] = 2.0  # no spread at all: the smallest sample with a spread to estimate
    return out
