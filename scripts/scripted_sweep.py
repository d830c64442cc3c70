"""Scripted-solution sweep: each task's oracle on each backend, a table of successes.

    python scripts/scripted_sweep.py                       # the four tabletop tasks, 20 episodes
    python scripts/scripted_sweep.py --episodes 5 --tasks LiftCube-v0 --backends mujoco

Prints, per (task, backend): successes / episodes, mean primitive steps per episode (all
episodes) and of the successful ones, episodes that raised or blew up, and wall seconds.
Observation settings are the env's defaults (128 px, 400 + 1000 points) unless --small.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TASKS = ("LiftCube-v0", "StackCube-v0", "PegInsertion-v0", "PickPlace-v0")
BACKENDS = ("mujoco", "pybullet", "sapien")
SMALL = dict(camera_size=96, n_object_points=64, n_background_points=192)


def sweep(task: str, backend: str, episodes: int, seed0: int, small: bool) -> dict:
    from policies.scripted import ScriptedPolicy
    from sgmp_bench.env import SgmpEnv
    from sgmp_bench.experiments.evaluation import run_episode

    t0 = time.perf_counter()
    env = SgmpEnv(task=task, backend=backend, **(SMALL if small else {}))
    pol = ScriptedPolicy()
    recs = []
    try:
        for seed in range(seed0, seed0 + episodes):
            recs.append(run_episode(env, pol, seed))
    finally:
        env.close()
    wins = [r for r in recs if r["success"]]
    return {
        "task": task,
        "backend": backend,
        "successes": len(wins),
        "episodes": len(recs),
        "mean_steps": sum(r["steps"] for r in recs) / len(recs),
        "mean_steps_success": sum(r["steps"] for r in wins) / len(wins) if wins else float("nan"),
        "errors": sum(r["error"] is not None for r in recs),
        "wall_s": time.perf_counter() - t0,
        "failed_seeds": [r["seed"] for r in recs if not r["success"]],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--backends", nargs="+", default=list(BACKENDS))
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1000, help="first episode seed")
    ap.add_argument("--small", action="store_true", help="the tests' small clouds (96 px)")
    args = ap.parse_args(argv)
    rows = [
        sweep(t, b, args.episodes, args.seed, args.small) for t in args.tasks for b in args.backends
    ]
    cols = ("success", "mean steps", "steps (succ.)", "errors", "wall s")
    head = f"| {'task':<16} | {'backend':<8} | " + " | ".join(cols) + " |"
    print(head)
    print("|" + "|".join("-" * (len(c)) for c in head.split("|")[1:-1]) + "|")
    for r in rows:
        print(
            f"| {r['task']:<16} | {r['backend']:<8} | {r['successes']:>3}/{r['episodes']:<3} "
            f"| {r['mean_steps']:>10.2f} | {r['mean_steps_success']:>13.2f} | {r['errors']:>6} "
            f"| {r['wall_s']:>6.1f} |"
        )
    for r in rows:
        if r["failed_seeds"]:
            print(f"failed seeds {r['task']} {r['backend']}: {r['failed_seeds']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
