"""How closely a trained agent imitates the scripted oracle, action by action: on the states the
oracle visits (demonstration seeds), the agent's greedy action next to the oracle's, as the
share of matching primitives and, where they match, the distance between their points, the
move_to targets (point + d4 x offset) and the yaws (a grasp's modulo pi, the gripper's symmetry;
also modulo pi/2, a cube's). Stream 0 of the demonstration seeds holds the episodes a
`train.demos.seed: 0` trial learned from; other streams were never seen.

Usage: python scripts/imitation_check.py RUN_FOLDER [--agent hacman_pp] [--seed 0]
           [--episodes 20] [--streams 0,7] [--out imitation.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from agent_behaviour import find_agent  # noqa: E402


def _ang(a: float) -> float:
    return abs((a + math.pi) % (2 * math.pi) - math.pi)


def _yaw(k: int, params) -> float | None:
    from sgmp_bench.primitives import PRIMITIVES, yaw_from_params

    at = PRIMITIVES[k].yaw_at
    return None if at is None else yaw_from_params(params[at], params[at + 1])


def compare(env, agent, policy, seeds) -> dict[str, list[float]]:
    """Per-step comparisons of `agent`'s greedy action with the oracle's along its episodes."""
    import numpy as np

    from sgmp_bench.primitives import PRIMITIVE_NAMES

    out: dict[str, list[float]] = {"primitive_match": []}
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        done = False
        while not done:
            a = policy.act(obs, env)
            g, _ = agent.act(obs, explore=False)
            k, kg = int(a["primitive"]), int(g["primitive"])
            out["primitive_match"].append(float(k == kg))
            if k == kg:
                name, pts = PRIMITIVE_NAMES[k], obs["points"]
                out.setdefault(f"{name}_point_cm", []).append(
                    100 * float(np.linalg.norm(pts[a["point"]] - pts[g["point"]]))
                )
                ya, yg = _yaw(k, a["params"]), _yaw(k, g["params"])
                if ya is not None:
                    d = ya - yg
                    sym = math.pi if name in ("grasp", "poke") else 2 * math.pi
                    out.setdefault(f"{name}_yaw_deg", []).append(
                        math.degrees(min(_ang(d + m * sym) for m in range(2)))
                    )
                    out.setdefault(f"{name}_yaw_mod90_deg", []).append(
                        math.degrees(min(_ang(d + m * math.pi / 2) for m in range(4)))
                    )
                if name == "move_to":
                    d4 = env.object.max_dimension  # move_to's offset unit
                    ta = pts[a["point"]] + d4 * np.asarray(a["params"][:3])
                    tg = pts[g["point"]] + d4 * np.asarray(g["params"][:3])
                    out.setdefault("move_to_target_xy_cm", []).append(
                        100 * float(np.linalg.norm((ta - tg)[:2]))
                    )
            obs, _, terminated, truncated, _ = env.step(a)
            done = terminated or truncated
    return out


def main(argv=None) -> dict:
    import numpy as np
    import torch

    from sgmp_bench import registry
    from sgmp_bench.env import make_env
    from sgmp_bench.experiments.suite import load_suite
    from sgmp_bench.experiments.training import make_agent
    from sgmp_bench.seeds import episode_seed

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="a run folder, or a results folder")
    ap.add_argument("--agent", default="hacman_pp")
    ap.add_argument("--seed", type=int, default=0, help="the training seed of the trial")
    ap.add_argument("--episodes", type=int, default=20, help="oracle episodes per stream")
    ap.add_argument("--streams", default="0,7", help="demonstration seed streams")
    ap.add_argument("--backend", help="default: the suite's training engine")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    suite = load_suite(args.folder / "suite.yaml")
    state = torch.load(find_agent(args.folder, args.agent, args.seed), weights_only=True)
    o = suite.observation
    agent = make_agent(args.agent, o.n_object_points + o.n_background_points, state["hyper"], 0)
    agent.load_state_dict(state)
    env = make_env(suite.task, args.backend or suite.train.backend, suite.task_options, o)
    policy = registry.resolve("policy", "scripted")(seed=0)
    report = {}
    for stream in (int(s) for s in args.streams.split(",")):
        seeds = [episode_seed("demonstration", j, stream=stream) for j in range(args.episodes)]
        raw = compare(env, agent, policy, seeds)
        report[f"stream{stream}"] = {
            k: {"mean": float(np.mean(v)), "median": float(np.median(v)), "n": len(v)}
            for k, v in raw.items()
        }
        print(f"stream {stream}:")
        for k, v in report[f"stream{stream}"].items():
            print(f"  {k:24s} mean {v['mean']:7.3f}  median {v['median']:7.3f}  (n={v['n']})")
    env.close()
    if args.out:
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    main()
