"""Training-step timings of HACMan++ at batch 64 for the two network sizes (one update =
TD3 critic step, plus the delayed actor step every fourth update, on a batch of DoubleBin-sized
observations: `cpu` with 100 + 300 points, `paper` with 400 + 1000 points)."""

import numpy as np
import pytest
import torch

from sgmp_bench.toy import ToyPointEnv
from sgmp_bench.train import make_agent
from tests.conftest import filled_buffer

SIZES = {"cpu": (100, 300), "paper": (400, 1000)}


@pytest.mark.parametrize("size", ["cpu", "paper"])
def test_train_step(benchmark, size):
    n_obj, n_bg = SIZES[size]
    env = ToyPointEnv(n_obj, n_bg)
    agent = make_agent("hacman_pp", env.n_points, {"net": size, "batch_size": 64}, seed=0)
    buf = filled_buffer(agent, env, n=70, capacity=128)
    batch = buf.sample(64, np.random.default_rng(0), agent.device)
    rounds = 8 if size == "cpu" else 2
    losses = benchmark.pedantic(agent.update, args=(batch,), rounds=rounds, warmup_rounds=1)
    assert np.isfinite(losses["critic_loss"])
    assert torch.get_num_threads() >= 1
