"""Score the finished training trials of a run folder on the suite's held-out episodes (seeds
suite.seed, suite.seed + 1, ...: the suite's own final evaluation), e.g. while other trials of
the run are still training. Prints one JSON line per seed.
Usage: python scripts/eval_trials.py RUN_DIR AGENT [--episodes N]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("agent")
    ap.add_argument("--episodes", type=int, default=None, help="default: the suite's episodes")
    args = ap.parse_args()
    import torch

    from sgmp_bench.experiments.pipeline import suite_env
    from sgmp_bench.experiments.suite import load_suite
    from sgmp_bench.experiments.training import evaluate_agent, load_trained

    torch.set_num_threads(1)
    suite = load_suite(args.run / "suite.yaml")
    env = suite_env(suite, suite.backends[0])
    n = suite.observation.n_object_points + suite.observation.n_background_points
    try:
        for d in sorted((args.run / "train" / args.agent).glob("**/seed*")):
            if not (d / "done.json").exists():
                continue
            seed = int(d.name.removeprefix("seed"))
            agent = load_trained(
                args.agent, d, n, dict(suite.agent_options.get(args.agent, {})), seed
            )
            row = evaluate_agent(agent, env, args.episodes or suite.episodes, suite.seed)
            print(json.dumps({"agent": args.agent, "seed": seed, **row}), flush=True)
    finally:
        env.close()


if __name__ == "__main__":
    main()
