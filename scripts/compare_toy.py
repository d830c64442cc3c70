"""The four learning agents on the known-optimum toy task (sgmp_bench/toy.py), several seeds.

A small, fast experiment on the property the paper's comparison turns on: choosing *where* to
act (the object point nearest a target marked by the goal flow) together with *which* primitive
(grasp when the target is in the upper half of the object layer, poke otherwise). Writes
results/toy/summary.json, curves.csv and curves.png.
Usage: python scripts/compare_toy.py [--steps 1200] [--seeds 0 1 2] [--workers 2]
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

AGENTS = ("hacman_pp", "pdqn", "raps", "hacman_logit")
# as tests/test_train.py: no BatchNorm (on this 16-point toy it needs ~3x the steps)
HYPER = {"norm": "none", "lr": 1e-3, "batch_size": 32, "tau": 0.01, "target_update_interval": 1}


def trial(agent: str, seed: int, steps: int, out: Path) -> dict:
    import torch

    from sgmp_bench.experiments.suite import TrainOptions
    from sgmp_bench.experiments.training import evaluate_agent, train_agent
    from sgmp_bench.toy import ToyPointEnv

    torch.set_num_threads(1)
    cfg = TrainOptions(
        steps=steps,
        random_steps=100,
        updates_per_step=2,
        eval_every=steps // 4,
        eval_episodes=100,
        checkpoint_every=steps,
    )
    hyper = dict(HYPER, actor_update_interval=2 if agent == "hacman_pp" else 1)
    run = out / "runs" / agent / f"seed{seed}"
    a = train_agent(
        agent, lambda: ToyPointEnv(8, 8, 0.05), cfg, run, hyper, seed=seed, progress=False
    )
    final = evaluate_agent(a, ToyPointEnv(8, 8, 0.05), 500, seed0=777_000)
    with open(run / "curve.csv") as f:
        curve = [(int(float(r["step"])), float(r["success_rate"])) for r in csv.DictReader(f)]
    return {"agent": agent, "seed": seed, "final_success": final["success_rate"], "curve": curve}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1200)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="results/toy")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(a, s) for a in AGENTS for s in args.seeds]
    with ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(trial, a, s, args.steps, out) for a, s in jobs]
        results = [f.result() for f in futures]
    from sgmp_bench.experiments.stats import bootstrap_ci

    summary = {
        "task": "toy (8 object + 8 background points, radius 0.05)",
        "steps": args.steps,
        "seeds": args.seeds,
        "eval_episodes": 500,
        "agents": {},
    }
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["agent", "seed", "step", "success_rate"])
        for r in results:
            for step, sr in r["curve"]:
                w.writerow([r["agent"], r["seed"], step, sr])
    for agent in AGENTS:
        finals = [r["final_success"] for r in results if r["agent"] == agent]
        lo, hi = bootstrap_ci(finals)
        summary["agents"][agent] = {
            "final_success_per_seed": finals,
            "mean": float(np.mean(finals)),
            "ci95_over_seeds": [lo, hi],
        }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    for agent in AGENTS:
        curves = [r["curve"] for r in results if r["agent"] == agent]
        steps = [s for s, _ in curves[0]]
        vals = np.array([[v for _, v in c] for c in curves])
        ax.plot(steps, vals.mean(0), marker="o", label=agent)
        ax.fill_between(steps, vals.min(0), vals.max(0), alpha=0.15)
    ax.set(
        xlabel="environment steps",
        ylabel="success (held-out seeds)",
        ylim=(-0.02, 1.02),
        title="toy grounding task: mean and range over seeds",
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)
    print(json.dumps(summary["agents"], indent=2))


if __name__ == "__main__":
    main()
