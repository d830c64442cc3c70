"""Pool the final evaluations of several runs of one suite (trials of the same recipe trained in
separate runs) per agent: success per training seed, pooled with its 95% Wilson interval, and
the probability of improvement of a reference agent over each other one (per-seed success as
runs; stratified-bootstrap interval). Writes JSON and prints a Markdown table. Usage:
    python scripts/pool_runs.py results/A/episodes.jsonl results/B/episodes.jsonl ...
        [--reference hacman_pp] [--backend mujoco] [--out pooled.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    from sgmp_bench.experiments.stats import (
        probability_of_improvement,
        probability_of_improvement_ci,
        wilson_interval,
    )

    ap = argparse.ArgumentParser()
    ap.add_argument("episodes", nargs="+", type=Path)
    ap.add_argument("--reference", default="hacman_pp")
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    by: dict[str, dict[int, list[dict]]] = {}
    for path in args.episodes:
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r.get("train_seed") is None or r["backend"] != args.backend:
                continue
            seeds = by.setdefault(r["policy"], {})
            if r["train_seed"] in seeds and r["seed"] in {
                x["seed"] for x in seeds[r["train_seed"]]
            }:
                raise SystemExit(f"{path}: {r['policy']} seed {r['train_seed']} scored twice")
            seeds.setdefault(r["train_seed"], []).append(r)
    out: dict[str, dict] = {}
    print("| agent | seeds | success per seed | pooled [95% Wilson] |")
    print("|---|---|---|---|")
    for agent, seeds in by.items():
        per = {s: sum(r["success"] for r in rs) / len(rs) for s, rs in sorted(seeds.items())}
        wins = sum(r["success"] for rs in seeds.values() for r in rs)
        n = sum(len(rs) for rs in seeds.values())
        lo, hi = wilson_interval(wins, n)
        out[agent] = {
            "per_seed": per,
            "episodes_per_seed": {s: len(rs) for s, rs in seeds.items()},
            "success_rate": wins / n,
            "success_ci95": [lo, hi],
            "episodes": n,
        }
        cells = " / ".join(f"{v:.2f}" for v in per.values())
        print(f"| {agent} | {len(per)} | {cells} | {wins / n:.3f} [{lo:.3f}, {hi:.3f}] ({n}) |")
    ref = out.get(args.reference)
    if ref:
        for agent, row in out.items():
            if agent == args.reference:
                continue
            x, y = [list(ref["per_seed"].values())], [list(row["per_seed"].values())]
            p = probability_of_improvement(x, y)
            lo, hi = probability_of_improvement_ci(x, y)
            row[f"p_{args.reference}_better"] = {"value": p, "ci95": [lo, hi]}
            print(
                f"P({args.reference} > {agent}) = {p:.2f} [{lo:.2f}, {hi:.2f}]; pooled gap "
                f"{ref['success_rate'] - row['success_rate']:+.3f}"
            )
    if args.out:
        report = {
            "backend": args.backend,
            "sources": [str(p) for p in args.episodes],
            "agents": out,
        }
        args.out.write_text(json.dumps(report, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
