"""Cross-backend transfer: train on one engine, score on all of them.

`run_transfer(suite, out_dir)` trains every learning agent of the suite on each training backend
under each randomisation variant (`suite.transfer`), for every seed of `suite.train.seeds`, or
loads the finished runs the suite names in `transfer.checkpoints`. Then it evaluates every
trained agent and every scripted policy on every backend of `suite.backends`, with the same
episode seeds everywhere, once per object split. Trials and evaluation jobs are independent and
go through `sgmp_bench.executor` (local processes, or Ray with `executor: ray`).

Success versus episode length comes from one evaluation at the longest length: an episode ends
at its first success, so "success within L steps" is "succeeded at step <= L" of that run.

The run folder gets train/<agent>/<train backend>/<variant>/seed<k>/ (training runs),
episodes.jsonl, learning_curves.{csv,png} and transfer.json:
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

import dataclasses
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sgmp_bench import __version__, registry
from sgmp_bench.evaluate import (
    _train_trial,
    machine_info,
    make_env,
    run_episode,
    write_learning_curves,
)
from sgmp_bench.executor import run_jobs
from sgmp_bench.rundir import write_json_atomic
from sgmp_bench.stats import wilson_interval
from sgmp_bench.suite import Suite, TaskEntry


@dataclasses.dataclass(frozen=True)
class Trial:
    agent: str
    train_backend: str
    variant: str
    seed: int

    @property
    def key(self) -> str:
        return f"{self.agent}/{self.train_backend}/{self.variant}/seed{self.seed}"


def trials(suite: Suite) -> list[Trial]:
    tr = suite.transfer
    return [
        Trial(a, b, v, s)
        for a in suite.policies
        if registry.is_learning(a)
        for b in tr.train_backends
        for v in tr.variants
        for s in suite.train.seeds
    ]


def trial_suite(suite: Suite, t: Trial) -> Suite:
    """The suite a trial trains with: its backend and its randomisation variant."""
    return dataclasses.replace(
        suite,
        train=dataclasses.replace(suite.train, backend=t.train_backend),
        randomize=suite.transfer.variants[t.variant],
    )


def run_dir(suite: Suite, out_dir: Path, t: Trial) -> Path:
    given = suite.transfer.checkpoints.get(t.key)
    if given:
        return Path(given)
    return out_dir / "train" / t.agent / t.train_backend / t.variant / f"seed{t.seed}"


def all_trial_configs(suite: Suite) -> dict[str, Any]:
    """Every training trial `run` or `transfer` would train for this suite, by key, with its
    resolved configuration (what `check_out_dir` compares)."""
    from sgmp_bench.evaluate import trial_config

    out = {
        f"{p}/{suite.train.backend}/seed{s}": trial_config(suite, p, s)
        for p in suite.policies
        if registry.is_learning(p)
        for s in suite.train.seeds
    }
    for t in trials(suite):
        out[f"transfer:{t.key}"] = trial_config(trial_suite(suite, t), t.agent, t.seed)
    return out


def _train(suite: Suite, t: Trial, folder: Path) -> None:
    # resume=True continues an interrupted trial from its last checkpoint
    _train_trial(trial_suite(suite, t), t.agent, t.seed, folder, True, False)


def _eval_entry(suite: Suite, split: str | None) -> TaskEntry:
    entry = suite.entries[0]
    opts = dict(entry.task_options)
    lengths = suite.transfer.episode_lengths
    if lengths:
        opts["episode_length"] = max(lengths)
    if split is not None:
        opts["object"] = split
    return TaskEntry(entry.task, opts, entry.label)


def _evaluate(
    suite: Suite, policy: str, t: Trial | None, folder: Path | None, backend: str, split: str | None
) -> list[dict[str, Any]]:
    """One evaluation job: `suite.episodes` episodes of one policy on one backend and split."""
    import torch

    torch.set_num_threads(suite.train.torch_threads)
    if t is None:
        pol = registry.resolve("policy", policy)(seed=suite.seed)
    else:
        from sgmp_bench.train import AgentPolicy, load_trained

        n = suite.observation.n_object_points + suite.observation.n_background_points
        hyper = dict(suite.agent_options.get(policy, {}))
        pol = AgentPolicy(load_trained(policy, folder, n, hyper, t.seed, "cpu"))
    # evaluation is never randomised: the other engines are the stand-in for the real world
    plain = dataclasses.replace(
        suite, randomize=dataclasses.replace(suite.randomize, evaluate=False)
    )
    env = make_env(plain, backend, _eval_entry(suite, split))
    try:
        recs = []
        for ep in range(suite.episodes):
            rec = run_episode(env, pol, suite.seed + ep)
            recs.append(
                {
                    "policy": policy,
                    "train_backend": None if t is None else t.train_backend,
                    "variant": None if t is None else t.variant,
                    "train_seed": None if t is None else t.seed,
                    "backend": backend,
                    "split": split,
                    **rec,
                }
            )
        return recs
    finally:
        env.close()


# ---- aggregation -----------------------------------------------------------------------------
def _rate(records: list[dict[str, Any]], length: int | None = None) -> dict[str, Any]:
    n = len(records)
    if length is None:
        s = sum(r["success"] for r in records)
    else:
        s = sum(r["success"] and r["steps"] <= length for r in records)
    lo, hi = wilson_interval(s, n)
    return {"success_rate": s / n if n else 0.0, "success_ci95": [lo, hi], "episodes": n}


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


def summarise(suite: Suite, records: list[dict[str, Any]]) -> dict[str, Any]:
    tr = suite.transfer
    lengths = list(tr.episode_lengths)
    splits = list(tr.object_splits) or [None]
    groups: dict[tuple, list] = {}
    for r in records:
        key = (r["policy"], r["train_backend"], r["variant"], r["backend"], r["split"])
        groups.setdefault(key, []).append(r)
    cells = []
    for (pol, tb, var, be, split), recs in groups.items():
        cell = {
            "policy": pol,
            "train_backend": tb,
            "variant": var,
            "eval_backend": be,
            "split": split,
            **_rate(recs),
            "mean_return": float(np.mean([r["return"] for r in recs])),
            "errors": sum(r["error"] is not None for r in recs),
            "train_seeds": sorted({r["train_seed"] for r in recs} - {None}),
        }
        if lengths:
            cell["success_at"] = {str(n): _rate(recs, n) for n in lengths}
        cells.append(cell)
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


def run_transfer(suite: Suite, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "suite.yaml").write_text(yaml.safe_dump(suite.to_dict(), sort_keys=False))
    ts = trials(suite)
    todo = [t for t in ts if not (run_dir(suite, out_dir, t) / "done.json").exists()]
    if progress:
        print(f"transfer: {len(todo)} of {len(ts)} training trials to run", file=sys.stderr)
    run_jobs(
        _train,
        [(suite, t, run_dir(suite, out_dir, t)) for t in todo],
        suite.executor,
        suite.train.workers,
    )
    splits = list(suite.transfer.object_splits) or [None]
    jobs = []
    for pol in suite.policies:
        owners = [t for t in ts if t.agent == pol] if registry.is_learning(pol) else [None]
        for t in owners:
            folder = None if t is None else run_dir(suite, out_dir, t)
            for be in suite.backends:
                for split in splits:
                    jobs.append((suite, pol, t, folder, be, split))
    if progress:
        print(f"transfer: {len(jobs)} evaluation jobs", file=sys.stderr)
    results = run_jobs(_evaluate, jobs, suite.executor, suite.transfer.eval_workers)
    records = [r for recs in results for r in recs]
    with open(out_dir / "episodes.jsonl", "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    curves: dict[str, list] = {}
    for t in ts:
        label = f"{t.agent} ({t.train_backend}, {t.variant})"
        curves.setdefault(label, []).append((t.seed, run_dir(suite, out_dir, t)))
    if curves:
        write_learning_curves(out_dir, curves)
    summary = summarise(suite, records)
    write_json_atomic(out_dir / "transfer.json", summary)
    return summary
