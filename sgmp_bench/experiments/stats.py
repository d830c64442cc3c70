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


def iqm(scores) -> float:
    """Interquartile mean: the mean of the middle 50% of the pooled scores (rliable; Agarwal et
    al., NeurIPS 2021), robust to outlying runs and less noisy than the median."""
    from scipy.stats import trim_mean

    v = np.ravel(np.asarray(scores, dtype=float))
    return float(trim_mean(v, 0.25)) if len(v) else float("nan")


def stratified_bootstrap_ci(
    runs_by_task, stat=iqm, n_boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95% percentile interval of `stat` over the pooled runs, resampling the runs of each task
    with replacement separately (the stratified bootstrap rliable recommends for few runs per
    task). `runs_by_task`: one 1-D sequence of per-run scores per task."""
    tasks = [np.asarray(r, dtype=float) for r in runs_by_task if len(r)]
    if not tasks:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    stats = np.empty(n_boot)
    for b in range(n_boot):
        stats[b] = stat(np.concatenate([rng.choice(r, size=len(r), replace=True) for r in tasks]))
    return (float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5)))
