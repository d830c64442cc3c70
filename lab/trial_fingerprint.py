"""A fingerprint of a whole one-env training trial: HACMan++ (and P-DQN) on the fake engine's
DoubleBin, with demonstrations, pretraining, random steps, online steps, curve points and a
checkpoint; the SHA-256 of the trained weights and of the learning curve's success column is
printed. A change to the training loop that keeps rollouts keeps both: run it on two trees,
`PYTHONPATH=<tree> python lab/trial_fingerprint.py`.
"""

import csv
import hashlib
import sys
import tempfile
from pathlib import Path

import torch

import tests.fake_backend  # noqa: F401  (registers the "fake" engine)
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.suite import DemoOptions, TrainOptions
from sgmp_bench.experiments.training import train_agent

POINTS = dict(camera_size=64, n_object_points=32, n_background_points=64)


def fingerprint(agent_name: str) -> str:
    torch.set_num_threads(1)
    cfg = TrainOptions(
        steps=30,
        random_steps=8,
        updates_per_step=1,
        eval_every=15,
        eval_episodes=2,
        checkpoint_every=15,
        demos=DemoOptions(episodes=2, pretrain=10),
    )
    hyper = {"batch_size": 8, "net": "small", "bc_weight": 1.0, "margin_weight": 1.0}
    with tempfile.TemporaryDirectory() as tmp:
        agent = train_agent(
            agent_name,
            lambda: SgmpEnv(backend="fake", **POINTS),
            cfg,
            Path(tmp),
            hyper,
            progress=False,
        )
        curve = [r["success_rate"] for r in csv.DictReader(open(Path(tmp) / "curve.csv"))]
    h = hashlib.sha256()
    for part in ("actor", "critic", "actor_target", "critic_target"):
        for k, v in getattr(agent, part).state_dict().items():
            h.update(k.encode())
            h.update(v.detach().cpu().numpy().tobytes())
    return f"{h.hexdigest()[:16]} curve {curve}"


if __name__ == "__main__":
    for name in sys.argv[1:] or ("hacman_pp", "pdqn"):
        print(name, fingerprint(name))
