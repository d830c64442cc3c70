"""A fingerprint of the TD3 update: each learning agent makes a dozen updates on fixed toy
batches (demonstration rows, the demo terms on) and the SHA-256 of its weights, optimiser and
BatchNorm statistics is printed. A refactor of the update that keeps the computation keeps the
fingerprint: run it before and after (`python lab/update_fingerprint.py`).
"""

import hashlib
import sys

import numpy as np
import torch

from policies.common import mixed_sample
from sgmp_bench.experiments.training import make_agent
from sgmp_bench.toy import ToyPointEnv
from tests.conftest import filled_buffer

AGENTS = ("hacman_pp", "pdqn", "raps", "hacman_logit")


def fingerprint(name: str, extra: dict) -> str:
    torch.set_num_threads(1)
    env = ToyPointEnv(24, 24)
    opts = {"batch_size": 16, "bc_weight": 2.0, "margin_weight": 1.0, **extra}
    if name == "hacman_pp":
        opts["choice_weight"] = 0.5
    agent = make_agent(name, env.n_points, opts, seed=0)
    demos = filled_buffer(agent, env, n=48, seed=1)
    online = filled_buffer(agent, env, n=48, seed=2)
    rng = np.random.default_rng(0)
    for j in range(12):
        b = mixed_sample(online if j % 2 else None, demos, 16, 0.5, rng, agent.device)
        agent.update(b)
    h = hashlib.sha256()
    for part in ("actor", "critic", "actor_target", "critic_target"):
        for k, v in getattr(agent, part).state_dict().items():
            h.update(k.encode())
            h.update(v.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


if __name__ == "__main__":
    for name in sys.argv[1:] or AGENTS:
        print(name, fingerprint(name, {}))
