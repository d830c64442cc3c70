"""What a trained agent does on a suite's held-out episodes, beyond its success rate: which
primitives it chooses, how often its grasps hold, how close it brings the object to the goal and
how much of the goal's orientation it keeps, and what each episode's steps were.

Reads a run folder (train/<agent>/<backend>/<variant>/seed<k>/agent.pt) or a results folder
(checkpoints/<agent>_seed<k>.pt), with the folder's resolved suite.yaml for the task, observation
and held-out seeds (suite.seed, suite.seed + 1, ...: the suite's own evaluation). Greedy actions,
as in the evaluation.
Usage: python scripts/agent_behaviour.py FOLDER --agent hacman_pp --seed 0
           [--backend mujoco] [--episodes 20] [--out behaviour.json] [--steps]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def find_agent(folder: Path, agent: str, seed: int) -> Path:
    """The saved agent of `seed` in a results folder or a run folder."""
    committed = folder / "checkpoints" / f"{agent}_seed{seed}.pt"
    if committed.exists():
        return committed
    found = sorted((folder / "train" / agent).glob(f"**/seed{seed}/agent.pt"))
    if not found:
        raise SystemExit(
            f"no {committed} and no train/{agent}/**/seed{seed}/agent.pt under {folder}: "
            "name a results folder with checkpoints or a run folder with finished trials"
        )
    return found[0]


def rotation_deg(q1, q2) -> float:
    """The angle (degrees) between two orientations (w, x, y, z)."""
    import numpy as np

    d = min(1.0, abs(float(np.dot(q1, q2)) / float(np.linalg.norm(q1) * np.linalg.norm(q2))))
    return math.degrees(2 * math.acos(d))


def _grounding(view, point) -> dict | None:
    """Where an action's point lies on the object: its horizontal distance from the object's
    centre and its depth below the object's top (metres)."""
    import numpy as np

    from sgmp_bench.spec import quat_to_matrix

    pose = view.object_pose
    if pose is None:
        return None
    top = float((view.object.local_vertices() @ quat_to_matrix(pose.quat).T)[:, 2].max())
    return {
        "point_from_centre_m": float(np.linalg.norm(np.asarray(point)[:2] - pose.pos[:2])),
        "point_below_top_m": float(pose.pos[2] + top - point[2]),
    }


def _medians(where: list[dict]) -> dict:
    """Median of each `_grounding` field over a list of them (and how many)."""
    import numpy as np

    out = {"n": len(where)}
    for key in ("point_from_centre_m", "point_below_top_m"):
        out[key] = float(np.median([w[key] for w in where])) if where else None
    return out


def behaviour(env, agent, seeds: list[int]) -> dict:
    """Per-episode step records and their totals for greedy `agent` on `env` at `seeds`."""
    import numpy as np

    from sgmp_bench.primitives import PRIMITIVE_NAMES

    grasp = PRIMITIVE_NAMES.index("grasp")
    uses, episodes = Counter(), []
    held_at, missed_at = [], []  # where the grasps were grounded
    grasps = held = faults = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        steps, best, info, r = [], math.inf, {}, 0.0
        for _ in range(env.spec.max_episode_steps if env.spec else 100):
            a = agent.act(obs, explore=False)[0]
            where = _grounding(env.unwrapped.privileged(), obs["points"][int(a["point"])])
            obs, r, term, trunc, info = env.step(a)
            name = PRIMITIVE_NAMES[int(a["primitive"])]
            uses[name] += 1
            if int(a["primitive"]) == grasp:
                grasps += 1
                held += bool(info.get("grasped"))
            step = {"primitive": name, "grasped": bool(info.get("grasped")), "reward": float(r)}
            if int(a["primitive"]) == grasp and where is not None:
                step.update(where)
                (held_at if step["grasped"] else missed_at).append(where)
            if info.get("sim_error"):
                faults += 1
                step["fault"] = info["sim_error"]
                steps.append(step)
                break
            view = env.unwrapped.privileged()
            if view.goal is not None and view.object_pose is not None:
                pose, goal = view.object_pose, view.goal
                step["xy_error_m"] = float(np.linalg.norm(pose.pos[:2] - goal.pos[:2]))
                step["rotation_error_deg"] = rotation_deg(pose.quat, goal.quat)
                best = min(best, step["xy_error_m"])
            steps.append(step)
            if term or trunc:
                break
        last = steps[-1]
        episodes.append(
            {
                "seed": seed,
                "success": bool(info.get("is_success", info.get("success", False))),
                "steps": steps,
                "final_reward": float(r),
                "final_xy_error_m": last.get("xy_error_m"),
                "final_rotation_error_deg": last.get("rotation_error_deg"),
                "best_xy_error_m": None if math.isinf(best) else best,
            }
        )

    def median(key):
        v = [e[key] for e in episodes if e[key] is not None]
        return float(np.median(v)) if v else None

    return {
        "episodes": len(episodes),
        "success": sum(e["success"] for e in episodes),
        "primitive_use": dict(uses),
        "grasps": grasps,
        "grasps_held": held,
        "faults": faults,
        "median_final_xy_error_m": median("final_xy_error_m"),
        "median_best_xy_error_m": median("best_xy_error_m"),
        "median_final_rotation_error_deg": median("final_rotation_error_deg"),
        "grasps_held_at": _medians(held_at),
        "grasps_missed_at": _medians(missed_at),
        "per_episode": episodes,
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="a results folder or a run folder (suite.yaml)")
    ap.add_argument("--agent", default="hacman_pp")
    ap.add_argument("--seed", type=int, default=0, help="the training seed of the agent")
    ap.add_argument("--backend", default=None, help="engine to run on (default: the suite's first)")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None, help="write the result as JSON here")
    ap.add_argument("--steps", action="store_true", help="print every episode's steps")
    args = ap.parse_args(argv)
    import torch

    from sgmp_bench.env import make_env
    from sgmp_bench.experiments.suite import load_suite
    from sgmp_bench.experiments.training import make_agent

    torch.set_num_threads(1)
    suite = load_suite(args.folder / "suite.yaml")
    backend = args.backend or suite.backends[0]
    env = make_env(suite.task, backend, suite.task_options, observation=suite.observation)
    try:
        state = torch.load(find_agent(args.folder, args.agent, args.seed), weights_only=True)
        agent = make_agent(args.agent, env.n_points, state["hyper"], seed=args.seed)
        agent.load_state_dict(state)
        seeds = [suite.seed + j for j in range(args.episodes)]
        result = {"agent": args.agent, "seed": args.seed, "backend": backend}
        result.update(behaviour(env, agent, seeds))
    finally:
        env.close()
    if args.steps:
        for e in result["per_episode"]:
            cells = []
            for s in e["steps"]:
                tag = s["primitive"] + ("*" if s["grasped"] else "")
                if "xy_error_m" in s:
                    tag += f" {s['xy_error_m'] * 100:.0f}cm/{s['rotation_error_deg']:.0f}deg"
                cells.append(tag)
            print(e["seed"], "success" if e["success"] else "-", " | ".join(cells))
    summary = {k: v for k, v in result.items() if k != "per_episode"}
    print(json.dumps(summary, indent=1))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
