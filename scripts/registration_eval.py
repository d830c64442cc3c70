"""Registration-based goal flow, measured: errors on the object set and what they cost the oracle.

1. For every object of every split (at scale 1) and `--poses` DoubleBin resets per object on MuJoCo,
   register the observed object points (the fused rig, all points) to the goal scan and record the
   rotation and translation error of the estimate against the true transform, plus ADD-S (which
   forgives symmetric objects their twins).
2. The flow-reading oracle (`scripted_flow`) on DoubleBin (cube, se2), `--episodes` episodes, with
   ground-truth goal flow and with registration flow, same seeds.
Writes results/registration/summary.json and prints a table.

    .venv/bin/python scripts/registration_eval.py [--poses 3] [--episodes 50]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from policies.scripted import FlowScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.evaluation import machine_info, run_episode
from sgmp_bench.experiments.stats import wilson_interval
from sgmp_bench.objects import SPLITS, split_objects

KW = dict(n_object_points=100, n_background_points=300)


def object_errors(poses: int) -> list[dict]:
    rows = []
    for split in SPLITS:
        for name in split_objects(split):
            env = SgmpEnv(
                backend="mujoco",
                task_options={"object": name, "goal_mode": "se3"},
                goal_flow="registration",
                **KW,
            )
            try:
                for seed in range(poses):
                    _, info = env.reset(seed=seed)
                    r = info.get("registration", {"failed": 1.0})
                    rows.append(
                        {"object": name, "category": env.object.category, "split": split, **r}
                    )
            finally:
                env.close()
    return rows


def oracle(episodes: int) -> dict:
    out = {}
    for mode in ("ground_truth", "registration"):
        env = SgmpEnv(backend="mujoco", goal_flow=mode, **KW)
        try:
            recs = [run_episode(env, FlowScriptedPolicy(), 5000 + s) for s in range(episodes)]
        finally:
            env.close()
        s = sum(r["success"] for r in recs)
        out[mode] = {
            "success_rate": s / episodes,
            "success_ci95": list(wilson_interval(s, episodes)),
            "episodes": episodes,
            "mean_final_distance": float(np.mean([r["final_distance"] for r in recs])),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--out", default="results/registration")
    args = ap.parse_args()
    rows = object_errors(args.poses)
    ok = [r for r in rows if "failed" not in r]
    stats = {}
    for split in SPLITS + ("all",):
        sel = [r for r in ok if split == "all" or r["split"] == split]
        stats[split] = {
            "cases": len(sel),
            "median_rotation_deg": float(np.median([r["rotation_deg"] for r in sel])),
            "median_translation_mm": 1000 * float(np.median([r["translation_m"] for r in sel])),
            "median_adds_mm": 1000 * float(np.median([r["adds_m"] for r in sel])),
            "rotation_under_10deg": float(np.mean([r["rotation_deg"] < 10 for r in sel])),
        }
    summary = {
        "machine": machine_info(),
        "per_split": stats,
        "failed": len(rows) - len(ok),
        "oracle_doublebin_cube_se2": oracle(args.episodes),
        "cases": rows,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for split, s in stats.items():
        print(
            f"{split:16s} {s['cases']:4d} cases: rotation {s['median_rotation_deg']:.1f} deg, "
            f"translation {s['median_translation_mm']:.1f} mm, ADD-S {s['median_adds_mm']:.1f} mm "
            f"(median); rotation < 10 deg in {s['rotation_under_10deg']:.0%}"
        )
    for mode, o in summary["oracle_doublebin_cube_se2"].items():
        lo, hi = o["success_ci95"]
        print(f"scripted_flow with {mode} flow: {o['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]")


if __name__ == "__main__":
    main()
