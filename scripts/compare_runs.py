"""Whether two runs of one agent learned alike: per training seed, its final held-out success
(the run's summary), the mean of its learning curve (every evaluation point: how fast it
learned) and of the curve's last quarter; then, per statistic, the two runs' means over seeds,
their difference, and the seeds' spread (the larger of the two runs' standard deviations over
seeds). "Within the spread" is |difference| <= spread. Written for `train.envs` N against 1
on the same suite; any two run folders of the same agent and seeds compare. Per seed, the
final episodes the two runs share (the same episode seeds and engine) are also compared
paired: McNemar's exact test, and the difference B - A with its interval.

    python scripts/compare_runs.py RUN_A RUN_B [--agent hacman_pp] [--json OUT]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from sgmp_bench.experiments.stats import mcnemar


def outcomes(run: Path, agent: str) -> dict[int, dict[tuple, bool]]:
    """{training seed: {(engine, split, episode seed): success}} of the run's final episodes."""
    out: dict[int, dict[tuple, bool]] = {}
    with open(run / "episodes.jsonl") as f:
        for line in f:
            r = json.loads(line)
            if r["policy"] == agent and r.get("train_seed") is not None:
                key = (r["backend"], r.get("split"), r["seed"])
                out.setdefault(int(r["train_seed"]), {})[key] = bool(r["success"])
    return out


def paired(run_a: Path, run_b: Path, agent: str) -> dict[int, dict]:
    """Per training seed both runs have, McNemar's test on their shared final episodes."""
    a, b = outcomes(run_a, agent), outcomes(run_b, agent)
    out = {}
    for seed in sorted(set(a) & set(b)):
        keys = sorted(set(a[seed]) & set(b[seed]), key=str)
        if keys:
            out[seed] = mcnemar([a[seed][k] for k in keys], [b[seed][k] for k in keys])
    return out


def per_seed(run: Path, agent: str) -> dict[int, dict[str, float]]:
    """{training seed: {final, curve_mean, curve_last}} of `agent`'s trials in `run`: final is
    its success over the run's final held-out episodes (episodes.jsonl, every engine)."""
    finals: dict[int, list[bool]] = {}
    with open(run / "episodes.jsonl") as f:
        for line in f:
            r = json.loads(line)
            if r["policy"] == agent and r.get("train_seed") is not None:
                finals.setdefault(int(r["train_seed"]), []).append(bool(r["success"]))
    out: dict[int, dict[str, float]] = {}
    for curve in sorted(run.glob(f"train/{agent}/*/*/seed*/curve.csv")):
        seed = int(curve.parent.name.removeprefix("seed"))
        with open(curve) as f:
            rates = [float(r["success_rate"]) for r in csv.DictReader(f)]
        last = rates[-max(1, len(rates) // 4) :]
        out[seed] = {
            "final": float(np.mean(finals[seed])),
            "curve_mean": float(np.mean(rates)),
            "curve_last": float(np.mean(last)),
        }
    if not out:
        raise SystemExit(f"{run}: no finished {agent} trials (train/{agent}/.../seed*/curve.csv)")
    return out


def compare(a: dict, b: dict) -> dict[str, dict[str, float]]:
    rows = {}
    for stat in ("final", "curve_mean", "curve_last"):
        va = np.array([a[s][stat] for s in sorted(a)])
        vb = np.array([b[s][stat] for s in sorted(b)])
        spread = float(
            max(va.std(ddof=1) if len(va) > 1 else 0, vb.std(ddof=1) if len(vb) > 1 else 0)
        )
        diff = float(vb.mean() - va.mean())
        rows[stat] = {
            "a_mean": float(va.mean()),
            "b_mean": float(vb.mean()),
            "difference": diff,
            "spread": spread,
            "within_spread": abs(diff) <= spread,
        }
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_a", type=Path)
    ap.add_argument("run_b", type=Path)
    ap.add_argument("--agent", default="hacman_pp")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    a, b = per_seed(args.run_a, args.agent), per_seed(args.run_b, args.agent)
    print(f"| seed | {args.run_a.name} final / curve mean / last quarter | {args.run_b.name} |")
    print("|---|---|---|")
    for s in sorted(set(a) | set(b)):
        cells = [
            " / ".join(f"{r[k]:.2f}" for k in ("final", "curve_mean", "curve_last")) if r else "-"
            for r in (a.get(s), b.get(s))
        ]
        print(f"| {s} | {cells[0]} | {cells[1]} |")
    rows = compare(a, b)
    print("\n| statistic | A mean | B mean | B - A | seeds' spread | within |")
    print("|---|---|---|---|---|---|")
    for k, r in rows.items():
        print(
            f"| {k} | {r['a_mean']:.3f} | {r['b_mean']:.3f} | {r['difference']:+.3f} | "
            f"{r['spread']:.3f} | {'yes' if r['within_spread'] else 'no'} |"
        )
    pairs = paired(args.run_a, args.run_b, args.agent)
    print("\n| seed | shared episodes | A only | B only | B - A [95%] | McNemar p |")
    print("|---|---|---|---|---|---|")
    for s, m in pairs.items():
        lo, hi = m["ci"]
        print(
            f"| {s} | {m['episodes']} | {m['a_only']} | {m['b_only']} | "
            f"{m['difference']:+.3f} [{lo:+.3f}, {hi:+.3f}] | {m['p_value']:.3f} |"
        )
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "a": str(args.run_a),
                    "b": str(args.run_b),
                    "agent": args.agent,
                    "per_seed": {"a": a, "b": b},
                    "compare": rows,
                    "paired": pairs,
                },
                indent=1,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
