"""Where a primitive step's time goes, per engine: CPU time per step of the random policy on the
default DoubleBin env (three 128 x 128 cameras, 400 + 1000 points, observation included, resets
untimed), split into physics (the engine's step calls), render (the rig's pictures), cloud
(fusion, cropping, downsampling, normals, sampling), penetration check, grasp estimation and
the rest (primitive logic, flow, proprioception). Pin it to one core (`taskset -c 1`); CPU time,
so another process on the other core moves it less.

    python scripts/bench_primitive_step.py --steps 60 --out results/bench/primitive-step-DATE.json

`--repeat R` alternates the engines R times and keeps every round, so that two trees can be
interleaved (run this script from each, in turn, with PYTHONPATH=<that tree>: run as a script,
it otherwise imports whichever tree the editable install points at; the JSON's "tree" and the
printed lines say which one it timed).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections import defaultdict

import sgmp_bench
from policies.random import RandomPolicy
from sgmp_bench import env as env_mod
from sgmp_bench import primitives as prim_mod
from sgmp_bench.env import SgmpEnv

PARTS = ("physics", "render", "cloud", "penetration", "grasp", "other")


def _timed(store: dict, key: str, fn):
    def wrapper(*a, **kw):
        t = time.process_time()
        try:
            return fn(*a, **kw)
        finally:
            store[key] += time.process_time() - t

    return wrapper


def time_engine(backend: str, steps: int, seed: int = 0) -> dict:
    env = SgmpEnv(backend=backend)
    pol = RandomPolicy(seed)
    spent: dict[str, float] = defaultdict(float)
    b = env.backend
    b.step = _timed(spent, "physics", b.step)
    b.render = _timed(spent, "render", b.render)
    # the cloud: rig_point_cloud, or fuse_rig + make_point_cloud in a tree from before it
    clouds = [n for n in ("rig_point_cloud", "fuse_rig", "make_point_cloud") if hasattr(env_mod, n)]
    patched = [
        *((env_mod, n) for n in clouds),
        (env_mod.penetration, "check"),
        (env_mod, "is_grasped"),
        (prim_mod, "is_grasped"),
    ]
    keys = ["cloud"] * len(clouds) + ["penetration", "grasp", "grasp"]
    saved = [(m, n, getattr(m, n)) for m, n in patched]
    for (m, n), k in zip(patched, keys, strict=True):
        setattr(m, n, _timed(spent, k, getattr(m, n)))
    try:
        obs, _ = env.reset(seed=seed)
        episode, total = seed, 0.0
        for _ in range(3):  # warm-up, untimed
            obs, _, te, tr, _ = env.step(pol.act(obs, env))
            if te or tr:
                episode += 1
                obs, _ = env.reset(seed=episode)
        spent.clear()
        for _ in range(steps):
            action = pol.act(obs, env)
            t = time.process_time()
            obs, _, te, tr, _ = env.step(action)
            total += time.process_time() - t
            if te or tr:
                kept = dict(spent)  # the reset's work is not the step's
                episode += 1
                obs, _ = env.reset(seed=episode)
                spent.clear()
                spent.update(kept)
    finally:
        for m, n, f in saved:
            setattr(m, n, f)
        env.close()
    per = {k: 1000 * spent[k] / steps for k in PARTS[:-1]}
    per["other"] = 1000 * total / steps - sum(per.values())
    return {
        "steps_per_s": steps / total,
        "ms_per_step": 1000 * total / steps,
        "parts_ms": {k: round(v, 2) for k, v in per.items()},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", nargs="+", default=["mujoco", "pybullet", "sapien"])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--label", default="")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    tree = os.path.dirname(os.path.dirname(os.path.abspath(sgmp_bench.__file__)))
    print(f"{args.label} timing the tree {tree}", flush=True)
    rounds = []
    for r in range(args.repeat):
        for backend in args.backends:
            res = time_engine(backend, args.steps, seed=r)
            rounds.append({"round": r, "backend": backend, **res})
            print(
                f"{args.label} {backend:9s} {res['steps_per_s']:6.1f} steps/s  "
                + "  ".join(f"{k} {v:.1f}" for k, v in res["parts_ms"].items()),
                flush=True,
            )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {
                    "label": args.label,
                    "tree": tree,
                    "date": time.strftime("%Y-%m-%d"),
                    "machine": platform.platform(),
                    "timer": "process_time",
                    "steps": args.steps,
                    "rounds": rounds,
                },
                f,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
