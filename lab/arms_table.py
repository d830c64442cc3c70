"""The table of a set of online arms started from one BC initialisation: per arm, its final
held-out success with its Wilson interval, the paired comparison with the initialisation on
the same episodes (episodes lost and gained, the difference with its interval, McNemar's exact
p), the validation curve and the critic diagnostics at its last point; as Markdown, and JSON.

    PYTHONPATH=. python lab/arms_table.py BC_RUN ARM_RUN... [--seed K] [--json OUT]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from sgmp_bench.experiments.stats import mcnemar, wilson_interval


def finals(run: Path, train_seed: int | None = None) -> dict[int, bool]:
    """{episode seed: success} of the run's final episodes (of one training seed when given)."""
    with open(run / "episodes.jsonl") as f:
        recs = list(map(json.loads, f))
    return {
        r["seed"]: bool(r["success"])
        for r in recs
        if train_seed is None or r.get("train_seed") == train_seed
    }


def rows_of(run: Path, name: str, train_seed: int | None = None) -> list[dict]:
    seed = "*" if train_seed is None else train_seed
    paths = sorted(run.glob(f"train/*/*/*/seed{seed}/{name}"))
    if not paths:
        return []
    with open(paths[0]) as f:
        return list(csv.DictReader(f))


def arm(bc: dict[int, bool], run: Path, train_seed: int | None = None) -> dict:
    f = finals(run, train_seed)
    keys = sorted(set(bc) & set(f))
    wins = sum(f[k] for k in keys)
    lo, hi = wilson_interval(wins, len(keys))
    curve = [float(r["success_rate"]) for r in rows_of(run, "curve.csv", train_seed)]
    diag = rows_of(run, "diagnostics.csv", train_seed)
    last = diag[-1] if diag else {}
    return {
        "arm": run.name.removeprefix("run-"),
        "heldout": wins / len(keys),
        "ci": [lo, hi],
        "vs_bc": mcnemar([bc[k] for k in keys], [f[k] for k in keys]),
        "curve": curve,
        "last_diagnostics": {k: float(v) for k, v in last.items() if k != "step"},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bc", type=Path)
    ap.add_argument("arms", type=Path, nargs="+")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--seed", type=int, help="the training seed (runs holding several)")
    args = ap.parse_args()
    bc = finals(args.bc, args.seed)
    out = [arm(bc, run, args.seed) for run in args.arms]
    n = len(bc)
    print(f"BC initialisation: {sum(bc.values()) / n:.2f} on {n} held-out episodes\n")
    print(
        "| arm | held-out [95%] | lost / gained vs BC | minus BC [95%] | McNemar p | "
        "validation curve | Q-return r | own wins |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for a in out:
        m, d = a["vs_bc"], a["last_diagnostics"]
        print(
            f"| {a['arm']} | {a['heldout']:.2f} [{a['ci'][0]:.2f}, {a['ci'][1]:.2f}] | "
            f"{m['a_only']} / {m['b_only']} | {m['difference']:+.2f} "
            f"[{m['ci'][0]:+.2f}, {m['ci'][1]:+.2f}] | {m['p_value']:.3f} | "
            f"{' '.join(f'{c:.2f}' for c in a['curve'])} | "
            f"{d.get('q_return_corr', float('nan')):+.2f} | {d.get('own_wins', float('nan')):.2f} |"
        )
    if args.json:
        args.json.write_text(json.dumps({"bc": str(args.bc), "arms": out}, indent=1) + "\n")


if __name__ == "__main__":
    main()
