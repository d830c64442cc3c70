"""From episode records to results: one `aggregate(records, by=...)` for every table, and the
transfer summary built on it.

`aggregate` groups records by the given keys and gives each group its success rate with a Wilson
95% interval, episodes, mean return, primitive steps per second, error count and training seeds
(and success within each episode length, `lengths`: an episode ends at its first success, so
"success within L steps" is "succeeded at step <= L").

`transfer_summary` (transfer.json):
  cells     one row per (policy, train backend, variant, eval backend, split)
  matrix    policy -> variant -> train backend -> eval backend -> success rate, 95% CI, episodes
  gap       policy -> variant -> train backend -> same-backend success minus the mean success on
            the other backends
  ranking   per (variant, train backend): the policies ranked on each eval backend, Kendall's tau
            between every pair of eval backends, and the mean maximum rank violation: for each
            other backend, the largest success margin by which a policy beats one ranked above it
            on the training backend (0 when the ranking holds), averaged over those backends
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from sgmp_bench import __version__
from sgmp_bench.experiments.evaluation import machine_info
from sgmp_bench.experiments.stats import wilson_interval
from sgmp_bench.experiments.suite import Suite


def _rate(records: list[dict[str, Any]], length: int | None = None) -> dict[str, Any]:
    n = len(records)
    if length is None:
        s = sum(r["success"] for r in records)
    else:
        s = sum(r["success"] and r["steps"] <= length for r in records)
    lo, hi = wilson_interval(s, n)
    return {"success_rate": s / n if n else 0.0, "success_ci95": [lo, hi], "episodes": n}


def aggregate(
    records: list[dict[str, Any]], by: Sequence[str], lengths: Sequence[int] = ()
) -> list[dict[str, Any]]:
    """One row per distinct value of the `by` keys (in order of first appearance)."""
    groups: dict[tuple, list] = {}
    for r in records:
        groups.setdefault(tuple(r.get(k) for k in by), []).append(r)
    rows = []
    for key, recs in groups.items():
        steps = sum(r["steps"] for r in recs)
        wall = sum(r.get("step_wall_s", 0.0) for r in recs)
        row = {
            **dict(zip(by, key, strict=True)),
            **_rate(recs),
            "mean_return": float(np.mean([r["return"] for r in recs])),
            "primitive_steps_per_s": steps / wall if wall > 0 else 0.0,
            "errors": sum(r.get("error") is not None for r in recs),
            # each failed episode's seed and cause (the engine's message), seed order
            "error_episodes": sorted(
                ({"seed": r.get("seed"), "error": r["error"]} for r in recs if r.get("error")),
                key=lambda e: (e["seed"] is None, e["seed"] or 0),
            ),
            "train_seeds": sorted({r.get("train_seed") for r in recs} - {None}),
        }
        if lengths:
            row["success_at"] = {str(n): _rate(recs, n) for n in lengths}
        rows.append(row)
    return rows


def max_rank_violation(reference: dict[str, float], other: dict[str, float]) -> float:
    """Largest margin by which a policy beats, on `other`, one ranked above it on `reference`."""
    worst = 0.0
    for a, b in itertools.permutations(reference, 2):
        if reference[a] > reference[b]:
            worst = max(worst, other[b] - other[a])
    return worst


def ranked_text(scores: dict[str, float]) -> str:
    """Policies best first, ties shown as ties: {"a": 0.5, "b": 0.2, "c": 0.5} -> "a = c > b"."""
    order = sorted(scores, key=lambda p: -scores[p])
    text = order[0] if order else ""
    for prev, p in itertools.pairwise(order):
        text += (" = " if scores[p] == scores[prev] else " > ") + p
    return text


def _ranking(scores: dict[str, dict[str, float]], train_backend: str) -> dict[str, Any]:
    """scores: eval backend -> policy -> success rate."""
    from scipy.stats import kendalltau

    backends = list(scores)
    out: dict[str, Any] = {
        "order": {b: sorted(scores[b], key=lambda p: -scores[b][p]) for b in backends},
        "order_text": {b: ranked_text(scores[b]) for b in backends},
    }
    taus = {}
    for a, b in itertools.combinations(backends, 2):
        pols = list(scores[a])
        x, y = [scores[a][p] for p in pols], [scores[b][p] for p in pols]
        tau = kendalltau(x, y).statistic if len(pols) > 1 else float("nan")
        taus[f"{a}~{b}"] = None if not np.isfinite(tau) else float(tau)
    out["kendall_tau"] = taus
    finite = [v for v in taus.values() if v is not None]
    out["mean_kendall_tau"] = float(np.mean(finite)) if finite else None
    others = [b for b in backends if b != train_backend]
    if train_backend in scores and others:
        out["mean_max_rank_violation"] = float(
            np.mean([max_rank_violation(scores[train_backend], scores[b]) for b in others])
        )
    else:
        out["mean_max_rank_violation"] = None
    return out


def transfer_summary(suite: Suite, records: list[dict[str, Any]]) -> dict[str, Any]:
    """transfer.json of a transfer run's episode records (see the module docstring)."""
    tr = suite.transfer
    lengths = list(tr.episode_lengths)
    splits = list(tr.object_splits) or [None]
    by = ("policy", "train_backend", "variant", "backend", "split")
    cells = []
    for row in aggregate(records, by, lengths):
        row["eval_backend"] = row.pop("backend")
        row.pop("primitive_steps_per_s")
        cells.append(row)
    main_split = splits[0]
    matrix: dict[str, Any] = {}
    gap: dict[str, Any] = {}
    for c in cells:
        if c["split"] != main_split:
            continue
        tbs = tr.train_backends if c["train_backend"] is None else [c["train_backend"]]
        vs = list(tr.variants) if c["variant"] is None else [c["variant"]]
        for v in vs:
            for tb in tbs:
                m = matrix.setdefault(c["policy"], {}).setdefault(v, {}).setdefault(tb, {})
                m[c["eval_backend"]] = {
                    k: c[k] for k in ("success_rate", "success_ci95", "episodes")
                }
    for pol, by_v in matrix.items():
        for v, by_tb in by_v.items():
            for tb, row in by_tb.items():
                others = [row[b]["success_rate"] for b in row if b != tb]
                if tb in row and others:
                    g = row[tb]["success_rate"] - float(np.mean(others))
                    gap.setdefault(pol, {}).setdefault(v, {})[tb] = g
    ranking = {}
    for v in tr.variants:
        for tb in tr.train_backends:
            scores: dict[str, dict[str, float]] = {}
            for pol, by_v in matrix.items():
                for be, cell in by_v.get(v, {}).get(tb, {}).items():
                    scores.setdefault(be, {})[pol] = cell["success_rate"]
            if scores:
                ranking[f"{v}/{tb}"] = _ranking(scores, tb)
    return {
        "suite": suite.name,
        "version": __version__,
        "machine": machine_info(),
        "budget": {
            "train_steps": suite.train.steps,
            "seeds": list(suite.train.seeds),
            "episodes": suite.episodes,
            "train_backends": list(tr.train_backends),
            "variants": list(tr.variants),
        },
        "cells": cells,
        "matrix": matrix,
        "gap": gap,
        "ranking": ranking,
    }
