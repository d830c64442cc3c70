"""Where a trained HACMan++ critic map puts move_to on StackCube-v0 (a learning diagnostic).

For a few held-out episodes: grasp the red cube at its highest observed point (scripted), then
read the agent's critic map in the grasped state: the spread of Q(move_to) over the background
points, where its argmax lies relative to the green cube, and the correlation of Q with minus the
horizontal distance to the green cube (> 0: the map prefers points near the green cube). Also
the size of the actor's and the critic's per-point features on the first start observation, and
how much they vary across the points.

    python scripts/stack_cube_qmap.py RUN_DIR/train/hacman_pp/seed0 [--episodes 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from policies.common import single
from policies.planning import GRASP, MOVE_TO
from policies.planning import action as _action
from sgmp_bench.experiments.pipeline import suite_env
from sgmp_bench.experiments.suite import load_suite
from sgmp_bench.experiments.training import make_agent
from sgmp_bench.tasks.base import object_pose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trial", type=Path, help="a training folder with checkpoint.pt")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--seed", type=int, default=20000)
    args = ap.parse_args()
    suite = load_suite(args.trial.parents[2] / "suite.yaml")
    if suite.task != "StackCube-v0":
        raise SystemExit(f"{args.trial}: trained on {suite.task}, not StackCube-v0")
    env = u = suite_env(suite, suite.train.backend)
    state = torch.load(args.trial / "checkpoint.pt", weights_only=True)
    agent = make_agent("hacman_pp", u.n_points, suite.agent_options.get("hacman_pp", {}), 0)
    agent.load_state_dict(state["agent"])
    rows = []
    features = {}
    for ep in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + ep)
        if ep == 0:  # the backbones' per-point features on the first start observation
            ob = single(obs, agent.cfg, agent.device)
            with torch.no_grad():
                for name, net in (("actor", agent.actor), ("critic", agent.critic)):
                    f = net.backbone(ob.pos, ob.feats, ob.geom)[0][0]
                    features[name] = {
                        "mean_abs": float(f.abs().mean()),
                        "mean_std_across_points": float(f.std(0).mean()),
                        "dead_channels": int((f == 0).all(0).sum()),
                        "channels": int(f.shape[1]),
                    }
        obj = np.flatnonzero(obs["mask"] > 0.5)
        top = obj[np.argmax(obs["points"][obj, 2])]
        obs, *_ = env.step(_action(GRASP, top, [0.0, 1.0]))
        if not u.grasped:
            rows.append({"episode": ep, "grasped": False})
            continue
        q, _, _ = agent.critic_map(obs)
        bg = np.flatnonzero(obs["mask"] < 0.5)
        green = object_pose(u.backend, u.task.base.name).pos
        dist = np.linalg.norm(obs["points"][bg, :2] - green[:2], axis=1)
        qm = q.numpy()[bg, MOVE_TO]
        rows.append(
            {
                "episode": ep,
                "grasped": True,
                "q_spread": float(qm.max() - qm.min()),
                "argmax_distance_to_green": float(dist[np.argmax(qm)]),
                "corr_q_minus_distance": float(np.corrcoef(qm, -dist)[0, 1]),
            }
        )
    env.close()
    out = {
        "trial": str(args.trial),
        "step": int(state["step"]),
        "features": features,
        "episodes": rows,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
