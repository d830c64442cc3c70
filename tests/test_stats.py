"""The statistics the reports use: Wilson intervals, IQM, the stratified bootstrap and the
probability of improvement."""

import math

import numpy as np
import pytest

from sgmp_bench.experiments.stats import bootstrap_ci, iqm, stratified_bootstrap_ci, wilson_interval


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)


def test_iqm_is_the_mean_of_the_middle_half_and_ignores_outliers():
    assert iqm(np.arange(100)) == pytest.approx(49.5)
    assert iqm([0.5] * 8 + [100.0, -100.0]) == pytest.approx(0.5)
    assert iqm([[0.2, 0.4], [0.6, 0.8]]) == pytest.approx(0.5)  # pooled
    rows = np.random.default_rng(1).uniform(size=(7, 12))
    np.testing.assert_allclose(iqm(rows, axis=1), [iqm(r) for r in rows])  # one per row


def test_stratified_bootstrap_resamples_within_each_task():
    # five runs that always succeed on one task and five that never do on another: resampling
    # within tasks keeps the pooled mean at 0.5 exactly; pooled resampling would not
    tasks = [np.ones(5), np.zeros(5)]
    assert stratified_bootstrap_ci(tasks, stat=np.mean) == (0.5, 0.5)
    assert bootstrap_ci(np.concatenate(tasks)) != (0.5, 0.5)
    rng = np.random.default_rng(0)
    runs = [rng.uniform(0, 1, 3) for _ in range(4)]
    lo, hi = stratified_bootstrap_ci(runs)
    assert lo <= iqm(np.concatenate(runs)) <= hi and lo < hi


def test_report_aggregates_runs_per_policy_and_engine():
    from sgmp_bench.experiments.report import aggregate_rows

    recs = []
    for seed, rate in ((0, 1.0), (1, 0.5), (2, 0.0)):
        for ep in range(4):
            ok = ep < rate * 4
            recs.append(
                dict(
                    task="A",
                    backend="mujoco",
                    policy="p",
                    train_backend="mujoco",
                    train_seed=seed,
                    success=ok,
                )
            )
    recs += [dict(task="A", backend="mujoco", policy="scripted", success=True)] * 3
    rows = {r[0]: r for r in aggregate_rows(recs)}
    assert rows["p"][1:4] == ["mujoco", "mujoco", "3 (1 task)"]
    assert rows["p"][4].startswith("0.50 [") and rows["p"][5].startswith("0.50 [")
    # one run: no IQM, and the interval of the mean is over its episodes
    assert rows["scripted"][1] == "-" and rows["scripted"][4] == "-"
    assert rows["scripted"][5] == "1.00 [0.44, 1.00] (3 ep.)"


def test_rankings_show_ties_as_ties():
    from sgmp_bench.experiments.aggregate import ranked_text

    assert ranked_text({"a": 0.5, "b": 0.2, "c": 0.5}) == "a = c > b"
    assert ranked_text({"x": 0.0, "y": 0.0}) == "x = y"
    assert ranked_text({"x": 1.0}) == "x"


def test_probability_of_improvement_counts_run_pairs_per_task():
    from sgmp_bench.experiments.stats import (
        probability_of_improvement,
        probability_of_improvement_ci,
    )

    # task 1: every run of x beats every run of y (1.0); task 2, x = [0.5, 0.5] against
    # y = [0.5, 1.0]: of the four pairs two tie (half each) and two lose: 0.25
    x, y = [[0.9, 0.8], [0.5, 0.5]], [[0.1, 0.2], [0.5, 1.0]]
    assert probability_of_improvement(x, y) == pytest.approx((1.0 + 0.25) / 2)
    assert probability_of_improvement(y, x) == pytest.approx((0.0 + 0.75) / 2)
    same = [[0.3, 0.6, 0.9]]
    assert probability_of_improvement(same, same) == pytest.approx(0.5)
    lo, hi = probability_of_improvement_ci([[0.9, 0.8, 0.95]], [[0.1, 0.2, 0.15]])
    assert lo == hi == 1.0  # x always wins, whatever the resample
    lo, hi = probability_of_improvement_ci(x, y, n_boot=300)
    assert 0 <= lo <= probability_of_improvement(x, y) <= hi <= 1


def test_report_lists_the_probability_of_improvement_per_pair():
    from sgmp_bench.experiments.report import improvement_rows

    def runs(policy, success):  # three trained seeds, two episodes each
        return [
            dict(
                task="A",
                backend="mujoco",
                policy=policy,
                train_backend="mujoco",
                train_seed=s,
                success=success,
            )
            for s in range(3)
            for _ in range(2)
        ]

    recs = runs("good", True) + runs("bad", False)
    (row,) = improvement_rows(recs)
    assert row[:3] == ["mujoco", "mujoco", "bad > good"] and row[3].startswith("0.00 [0.00, 0.00]")
    # one run a side: no run-level probability, the episodes' difference with its interval
    one = [r for r in recs if r["train_seed"] == 0]
    (row,) = improvement_rows(one)
    assert row[3] == "- (episodes: -1.00 [-1.00, -1.00])" and row[4] == "1 vs 1"


def test_mcnemar_counts_the_discordant_pairs_and_tests_them_exactly():
    from sgmp_bench.experiments.stats import mcnemar

    a = [True] * 10 + [False] * 10
    b = [False] * 2 + [True] * 8 + [True] * 8 + [False] * 2  # 2 lost, 8 gained
    m = mcnemar(a, b)
    assert (m["a_only"], m["b_only"], m["episodes"]) == (2, 8, 20)
    assert m["difference"] == pytest.approx(0.3)
    assert m["p_value"] == pytest.approx(2 * sum(math.comb(10, k) for k in range(3)) / 2**10)
    lo, hi = m["ci"]
    assert lo < 0.3 < hi
    assert mcnemar(a, a)["p_value"] == 1.0 and mcnemar(a, a)["difference"] == 0
    with pytest.raises(ValueError, match="paired"):
        mcnemar(a, b[:-1])
