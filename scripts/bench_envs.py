"""Environment steps per second of a trial's random phase with 1 and N envs (train.envs).

What a training round does before any update -- each env's random admissible action drawn by the
agent, the envs stepped (in worker processes when N > 1), every observation's geometry computed
for the buffer where its env runs -- timed over the same number of environment steps for each
N, after the envs are built and reset (start-up is reported apart). Wall-clock time: the point
of N envs is to use more cores. Usage:
    python scripts/bench_envs.py [--task DoubleBin-v0] [--backend mujoco] [--steps 300]
        [--envs 1,2] [--out results/bench/envs-<date>.json]
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def make(task: str, backend: str, options: dict):
    from sgmp_bench.env import SgmpEnv

    return SgmpEnv(
        task,
        backend,
        task_options=options,
        camera_size=128,
        n_object_points=64,
        n_background_points=192,
    )


def measure(task: str, backend: str, options: dict, n: int, steps: int) -> dict:
    import torch

    from policies.common import obs_arrays
    from sgmp_bench.experiments.envpool import EnvPool
    from sgmp_bench.experiments.training import make_agent
    from sgmp_bench.seeds import episode_seed

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    pool = EnvPool(functools.partial(make, task, backend, options), n)
    agent = make_agent("hacman_pp", pool.n_points, {}, 0, task_defaults=pool.agent_defaults)
    pool.set_post(functools.partial(obs_arrays, cfg=agent.cfg))  # as train_agent does
    started = 0
    obs = [None] * n
    try:
        for i in range(n):
            obs[i], _, _ = pool.reset(i, episode_seed("training", started))
            started += 1
        t1 = time.perf_counter()
        done = 0
        while done < steps:
            active = range(min(n, steps - done))
            acts = {i: agent.random_action(obs[i])[0] for i in active}
            for i, (o, _, term, trunc, _, _) in pool.step(acts).items():
                obs[i] = o
                if term or trunc:
                    obs[i], _, _ = pool.reset(i, episode_seed("training", started))
                    started += 1
            done += len(active)
        t2 = time.perf_counter()
    finally:
        pool.close()
    return {
        "envs": n,
        "steps": steps,
        "episodes": started,
        "start_s": t1 - t0,
        "loop_s": t2 - t1,
        "steps_per_s": steps / (t2 - t1),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="DoubleBin-v0")
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--envs", default="1,2")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    from sgmp_bench.experiments.evaluation import machine_info

    options = {"object": "cube5", "goal_mode": "se2"} if args.task == "DoubleBin-v0" else {}
    rows = []
    for n in (int(x) for x in args.envs.split(",")):
        rows.append(measure(args.task, args.backend, options, n, args.steps))
        r = rows[-1]
        print(
            f"envs {n}: {r['steps_per_s']:.1f} env steps/s ({r['steps']} steps in "
            f"{r['loop_s']:.1f} s; start-up {r['start_s']:.1f} s)",
            flush=True,
        )
    base = rows[0]["steps_per_s"]
    for r in rows:
        r["speedup"] = r["steps_per_s"] / base
    date = datetime.date.today().isoformat()
    out = args.out or Path("results/bench") / f"envs-{date}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "what": "random-phase env steps/s per train.envs (wall clock)",
        "date": date,
        "task": args.task,
        "backend": args.backend,
        "machine": machine_info(),
        "rows": rows,
    }
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
