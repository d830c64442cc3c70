"""Where a trained agent's LiftCube episodes fail: per held-out episode, the cube's yaw, the
first grasp's yaw relative to the cube's faces (0-45 degrees, 0 = square to a face), whether it
held, whether its point was a good one (top face, near the centre), and the outcome. Usage:
python scripts/lift_diagnostic.py RUN_DIR/train/hacman_pp/seed0 SUITE.yaml [--episodes 40]"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def quat_yaw(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def face_offset(grasp_yaw: float, cube_yaw: float) -> float:
    """Degrees between the grasp's closing axis and the nearest cube face normal (0-45)."""
    d = math.degrees(grasp_yaw - cube_yaw) % 90.0
    return min(d, 90.0 - d)


def good_points(pts: np.ndarray, is_obj: np.ndarray) -> np.ndarray:
    """Points on the cube's top face within 1.5 cm (horizontally) of the object's centre: in the
    collected grasps every such grasp held the cube (150 of 150), against 0.55-0.66 elsewhere."""
    obj = pts[is_obj]
    top = pts[:, 2] > obj[:, 2].max() - 0.008
    near = np.linalg.norm(pts[:, :2] - obj[:, :2].mean(0), axis=1) < 0.015
    return is_obj & top & near


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("trial")
    ap.add_argument("suite")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed0", type=int, default=900_000)
    args = ap.parse_args()
    import torch

    from sgmp_bench.experiments.pipeline import suite_env
    from sgmp_bench.experiments.suite import load_suite
    from sgmp_bench.experiments.training import load_trained
    from sgmp_bench.primitives import PRIMITIVE_NAMES, yaw_from_params

    torch.set_num_threads(1)
    suite = load_suite(args.suite)
    env = suite_env(suite, suite.train.backend)
    agent = load_trained(suite.policies[0], Path(args.trial), env.n_points, {}, 0)
    rows = []
    for j in range(args.episodes):
        obs, _ = env.reset(seed=args.seed0 + j)
        cube_yaw = quat_yaw(np.asarray(env.backend.get_object_pose(env.object.name)[1]))
        steps, done, info = [], False, {}
        while not done:
            action, _ = agent.act(obs, explore=False)
            k = action["primitive"]
            rec = {"primitive": PRIMITIVE_NAMES[k], "point": action["point"]}
            if PRIMITIVE_NAMES[k] == "grasp":
                good = good_points(obs["points"], obs["mask"] > 0.5)
                rec["good_point"] = bool(good[action["point"]])
                rec["good_share"] = float(good.sum() / max(1, (obs["mask"] > 0.5).sum()))
                y = yaw_from_params(*action["params"][:2])
                rec["face_offset_deg"] = round(face_offset(y, cube_yaw), 1)
            obs, _, term, trunc, info = env.step(action)
            rec["grasped_after"] = bool(obs["valid_primitives"][2])
            steps.append(rec)
            done = term or trunc
        rows.append(
            {
                "cube_yaw_deg": round(math.degrees(cube_yaw), 1),
                "success": bool(info["success"]),
                "steps": steps,
            }
        )
    env.close()
    grasps = [s for r in rows for s in r["steps"] if s["primitive"] == "grasp"]
    held = [s["face_offset_deg"] for s in grasps if s["grasped_after"]]
    missed = [s["face_offset_deg"] for s in grasps if not s["grasped_after"]]
    print("grasp points:", [s["point"] for s in grasps][:40])
    print(f"success {np.mean([r['success'] for r in rows]):.2f} over {len(rows)} episodes")
    med = lambda v: float(np.median(v)) if v else float("nan")  # noqa: E731
    print(
        f"grasps {len(grasps)}: held {len(held)} (face offset median {med(held):.1f} deg), "
        f"missed {len(missed)} (median {med(missed):.1f} deg)"
    )
    seq = {}
    for r in rows:
        key = " ".join(s["primitive"] for s in r["steps"])
        seq[key] = seq.get(key, 0) + 1
    print("primitive sequences:", seq)
    if grasps:
        good = np.mean([s["good_point"] for s in grasps])
        share = np.mean([s["good_share"] for s in grasps])
        print(
            f"grasps at a top-face point near the centre: {good:.2f}"
            f" (such points are {share:.2f} of the object's)"
        )


if __name__ == "__main__":
    main()
