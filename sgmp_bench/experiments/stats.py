"""Statistics for success rates and returns."""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (sensible at 0 and n successes)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_ci(values, n_boot: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of the mean."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    means = rng.choice(v, size=(n_boot, len(v)), replace=True).mean(axis=1)
    return (float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)))


def iqm(scores, axis: int | None = None):
    """Interquartile mean: the mean of the middle 50% of the pooled scores (rliable; Agarwal et
    al., NeurIPS 2021), robust to outlying runs and less noisy than the median. With `axis`,
    one IQM per slice along it (an array)."""
    from scipy.stats import trim_mean

    v = np.asarray(scores, dtype=float)
    if axis is not None:
        return trim_mean(v, 0.25, axis=axis)
    v = np.ravel(v)
    return float(trim_mean(v, 0.25)) if len(v) else float("nan")


def stratified_bootstrap_ci(
    runs_by_task, stat=iqm, n_boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95% percentile interval of `stat` over the pooled runs, resampling the runs of each task
    with replacement separately (the stratified bootstrap rliable recommends for few runs per
    task). `runs_by_task`: one 1-D sequence of per-run scores per task; `stat(samples, axis=1)`
    gives one value per row of an (n_boot, runs) array (`iqm`, `np.mean`): all resamples are
    drawn and scored at once."""
    tasks = [np.asarray(r, dtype=float) for r in runs_by_task if len(r)]
    if not tasks:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    samples = np.concatenate(
        [r[rng.integers(0, len(r), size=(n_boot, len(r)))] for r in tasks], axis=1
    )
    stats = np.asarray(stat(samples, axis=1), dtype=float)
    return (float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5)))


def probability_of_improvement(x_by_task, y_by_task) -> float:
    """P(X > Y) (ties count half) between the runs of two algorithms, averaged over tasks:
    rliable's probability of improvement (Agarwal et al. 2021), each task's term the Mann-Whitney
    U statistic over the run pairs divided by their number (scipy.stats.mannwhitneyu). The
    arguments: one 1-D sequence of per-run scores per task, tasks in the same order."""
    from scipy.stats import mannwhitneyu

    terms = []
    for x, y in zip(x_by_task, y_by_task, strict=True):
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if len(x) and len(y):
            terms.append(float(mannwhitneyu(x, y).statistic) / (len(x) * len(y)))
    return float(np.mean(terms)) if terms else float("nan")


def probability_of_improvement_ci(
    x_by_task, y_by_task, n_boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95% stratified-bootstrap interval of `probability_of_improvement`: each task's runs of
    each algorithm resampled with replacement, separately."""
    xs = [np.asarray(v, dtype=float) for v in x_by_task]
    ys = [np.asarray(v, dtype=float) for v in y_by_task]
    rng = np.random.default_rng(seed)
    stats = []
    for _ in range(n_boot):
        bx = [v[rng.integers(0, len(v), len(v))] if len(v) else v for v in xs]
        by = [v[rng.integers(0, len(v), len(v))] if len(v) else v for v in ys]
        stats.append(probability_of_improvement(bx, by))
    return (float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5)))


def mcnemar(a, b) -> dict[str, float]:
    """McNemar's exact test of two policies scored on the same episodes (paired booleans a, b):
    the discordant counts (a only, b only), the difference of success rates b - a with its 95%
    Wald interval for paired proportions, and the two-sided exact binomial p-value of the
    discordant pairs (1 when there are none)."""
    from scipy.stats import binomtest

    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape or a.ndim != 1 or len(a) == 0:
        raise ValueError(
            f"paired outcomes of equal, non-zero length needed: {a.shape} vs {b.shape}"
        )
    n = len(a)
    only_a, only_b = int((a & ~b).sum()), int((b & ~a).sum())
    diff = (only_b - only_a) / n
    var = (only_a + only_b) / n**2 - diff**2 / n
    half = 1.959964 * math.sqrt(max(var, 0.0))
    p = binomtest(only_b, only_a + only_b).pvalue if only_a + only_b else 1.0
    return {
        "episodes": n,
        "a_only": only_a,
        "b_only": only_b,
        "difference": diff,
        "ci": (diff - half, diff + half),
        "p_value": float(p),
    }
