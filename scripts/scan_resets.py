"""Reset every seed of DoubleBin's object splits on every engine and list the resets that fail.

A reset that settles an object into a floor on one engine only biases that engine's score; this
finds them (the penetration check, `sgmp_bench.penetration`, raises SimulationError). Writes
JSON with each engine x split's failures (seed, object, message). Usage:
    python scripts/scan_resets.py [--seeds 200] [--backends mujoco,pybullet,sapien]
        [--splits train,unseen_instance,unseen_category] [--out results/resets/scan.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def scan(backend: str, split: str, seeds: int) -> dict:
    from sgmp_bench.backend import SimulationError
    from sgmp_bench.env import SgmpEnv

    env = SgmpEnv(
        "DoubleBin-v0",
        backend,
        task_options={"object": split},
        camera_size=64,
        n_object_points=16,
        n_background_points=32,
    )
    failed = []
    t0 = time.perf_counter()
    try:
        for seed in range(seeds):
            try:
                env.reset(seed=seed)
            except SimulationError as exc:
                failed.append({"seed": seed, "object": env.episode.object_key, "error": str(exc)})
    finally:
        env.close()
    return {
        "backend": backend,
        "split": split,
        "seeds": seeds,
        "failed": failed,
        "wall_s": time.perf_counter() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--backends", default="mujoco,pybullet,sapien")
    ap.add_argument("--splits", default="train,unseen_instance,unseen_category")
    ap.add_argument("--out", type=Path, default=Path("results/resets/scan.json"))
    args = ap.parse_args()
    rows = []
    for b in args.backends.split(","):
        for s in args.splits.split(","):
            rows.append(scan(b, s, args.seeds))
            r = rows[-1]
            print(
                f"{b:9s} {s:16s} {len(r['failed'])} of {r['seeds']} resets failed "
                f"({r['wall_s']:.0f} s)",
                flush=True,
            )
            for f in r["failed"]:
                print(f"    seed {f['seed']} ({f['object']}): {f['error']}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
