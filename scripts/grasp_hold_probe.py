"""How firmly each engine holds a grasped LiftCube cube (the probe behind README's note on the
transfer gap). For grasp yaws 0-45 degrees off the cube's faces and grasp points 0 or 1 cm off
its centre, 4 resets each (seeds 100-103): grasp, then one move_delta -- straight up, or up with
a sideways move and a 0.8 rad turn (`--turn`) -- and count successes (cube centre >= 0.2 m).

    python scripts/grasp_hold_probe.py [--turn]
"""

from __future__ import annotations

import argparse

import numpy as np

from policies.planning import GRASP, MOVE_DELTA, yaw_params
from sgmp_bench.env import SgmpEnv
from sgmp_bench.spec import quat_to_matrix
from sgmp_bench.tasks.base import object_pose

YAWS = (0, 10, 20, 30, 35, 40, 45)


def probe(backend: str, turn: bool) -> list[tuple[int, float, int]]:
    env = SgmpEnv(
        task="LiftCube-v0",
        backend=backend,
        camera_size=96,
        n_object_points=200,
        n_background_points=400,
    )
    delta = [0.6, -0.6, 1.0, np.sin(0.8), np.cos(0.8)] if turn else [0.0, 0.0, 1.0, 0.0, 1.0]
    out = []
    try:
        for deg in YAWS:
            for off in (0.0, 0.01):
                held = 0
                for seed in range(100, 104):
                    obs, _ = env.reset(seed=seed)
                    pose = object_pose(env.backend, "object")
                    r = quat_to_matrix(pose.quat)
                    face = np.arctan2(r[1, 0], r[0, 0])  # the cube's x axis
                    idx = np.flatnonzero(obs["mask"] > 0.5)
                    aside = off * np.array([np.cos(face + 1.2), np.sin(face + 1.2)])
                    target = np.r_[pose.pos[:2] + aside, obs["points"][idx, 2].max()]
                    i = idx[np.argmin(np.linalg.norm(obs["points"][idx] - target, axis=1))]
                    close = face + np.radians(deg)  # the fingers close along this direction
                    theta = np.arctan2(-np.cos(close), np.sin(close))
                    p = np.r_[yaw_params(theta), 0.0, 0.0, 0.0].astype(np.float32)
                    _, _, _, _, info = env.step({"primitive": GRASP, "point": int(i), "params": p})
                    if not info["grasped"]:
                        continue
                    a = {"primitive": MOVE_DELTA, "point": 0, "params": np.float32(delta)}
                    _, _, _, _, info = env.step(a)
                    held += bool(info["success"])
                out.append((deg, off, held))
    finally:
        env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turn", action="store_true", help="lift with a sideways move and a turn")
    args = ap.parse_args()
    for backend in ("mujoco", "pybullet", "sapien"):
        rows = probe(backend, args.turn)
        total = sum(h for _, _, h in rows)
        cells = " ".join(f"{d}deg/{int(o * 100)}cm:{h}/4" for d, o, h in rows)
        print(f"{backend}: {total}/{4 * len(rows)}  {cells}", flush=True)


if __name__ == "__main__":
    main()
