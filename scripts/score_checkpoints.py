"""Score a results folder's committed checkpoints (checkpoints/<agent>_seed<k>.pt, written by
scripts/collect_run.py) on any engines with this checkout's code: the folder's resolved
suite.yaml gives the task, observation and held-out episodes (seeds suite.seed, suite.seed + 1,
...: the suite's own final evaluation). Re-running it where the run was made reproduces the
run's summary; after a change of physics it says what the change did to the trained agents.
Usage: python scripts/score_checkpoints.py results/learning-lift --agent hacman_pp
           [--backends mujoco,pybullet,sapien] [--seed N] [--out scores.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path, help="a results folder with suite.yaml and checkpoints/")
    ap.add_argument("--agent", default="hacman_pp")
    ap.add_argument("--backends", default="mujoco,pybullet,sapien")
    ap.add_argument("--out", type=Path, default=None, help="write the scores as JSON here")
    ap.add_argument(
        "--seed",
        type=int,
        default=None,
        help="the first final-evaluation seed (default: the suite's); pick one past every seed "
        "the checkpoints were trained on",
    )
    args = ap.parse_args()
    import torch

    from sgmp_bench.env import make_env
    from sgmp_bench.experiments.suite import load_suite
    from sgmp_bench.experiments.training import evaluate_agent, make_agent

    torch.set_num_threads(1)
    suite = load_suite(args.folder / "suite.yaml")
    ckpts = sorted((args.folder / "checkpoints").glob(f"{args.agent}_seed*.pt"))
    if not ckpts:
        sys.exit(f"no checkpoints/{args.agent}_seed*.pt in {args.folder}")
    scores: dict[str, dict] = {}
    for backend in args.backends.split(","):
        env = make_env(suite.task, backend, suite.task_options, observation=suite.observation)
        for path in ckpts:
            state = torch.load(path, weights_only=True)
            seed = int(path.stem.rsplit("seed", 1)[1])
            agent = make_agent(args.agent, env.n_points, state["hyper"], seed=seed)
            agent.load_state_dict(state)
            seed0 = suite.seed if args.seed is None else args.seed
            r = evaluate_agent(agent, env, suite.episodes, seed0=seed0)
            r["seeds"] = [seed0, seed0 + suite.episodes - 1]
            scores[f"{backend}/seed{seed}"] = r
            print(
                f"{backend} seed {seed}: success {r['success_rate']:.2f} "
                f"[{r['ci_lo']:.2f}, {r['ci_hi']:.2f}], mean return {r['mean_return']:.2f}"
            )
        env.close()
    if args.out:
        args.out.write_text(json.dumps(scores, indent=1) + "\n")


if __name__ == "__main__":
    main()
