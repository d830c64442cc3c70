"""Training-step timings at batch 64 (one update = TD3 critic step, plus the delayed actor step
at each agent's interval, on a batch of random-action transitions).

`cpu` size: the four agents on 64 + 192 points (the learning suites' observation); the targets
on one core are HACMan++ <= 50 ms, P-DQN and RAPS <= 35 ms. `small` size: the same on the
cheaper network. `paper` size: HACMan++ on
400 + 1000 points. Run on one core with `make bench` (writes results/bench/latest.json). Each
`cpu` and `small` case also records its matmul GFLOP per update (`extra_info`), which does not
depend on how busy the machine is."""

import numpy as np
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from sgmp_bench.experiments.training import make_agent
from sgmp_bench.toy import ToyPointEnv
from tests.conftest import filled_buffer

CASES = [
    ("hacman_pp", "cpu", (64, 192)),
    ("pdqn", "cpu", (64, 192)),
    ("raps", "cpu", (64, 192)),
    ("hacman_logit", "cpu", (64, 192)),
    ("hacman_pp", "small", (64, 192)),
    ("pdqn", "small", (64, 192)),
    ("raps", "small", (64, 192)),
    ("hacman_logit", "small", (64, 192)),
    ("hacman_pp", "paper", (400, 1000)),
]


@pytest.mark.parametrize(
    ("agent_name", "size", "points"), CASES, ids=[f"{a}-{s}" for a, s, _ in CASES]
)
def test_train_step(benchmark, agent_name, size, points):
    env = ToyPointEnv(*points)
    # run once untimed (`--benchmark-disable`, as in `make test`), the `paper` case checks that
    # its update runs at batch 8: at 64 it took 38 s of the test pass
    bs = 8 if size == "paper" and benchmark.disabled else 64
    agent = make_agent(agent_name, env.n_points, {"net": size, "batch_size": bs}, seed=0)
    buf = filled_buffer(agent, env, n=70, capacity=128)
    # half the rows grasped, as in a task's replay buffer
    buf.store["obs_valid"][: buf.size : 2] = np.array([0, 0, 1, 1, 1], bool)
    buf.store["next_valid"][1 : buf.size : 2] = np.array([0, 0, 1, 1, 1], bool)
    batch = buf.sample(bs, np.random.default_rng(0), agent.device)
    rounds = 2 if size == "paper" else 8
    losses = benchmark.pedantic(agent.update, args=(batch,), rounds=rounds, warmup_rounds=1)
    assert np.isfinite(losses["critic_loss"])
    if size != "paper":  # the work per update, machine-independent: matmul FLOPs over one
        # actor-update interval (a `paper` update takes ~30 s: not counted)
        n = agent.hp.actor_update_interval
        with FlopCounterMode(display=False) as flops:
            for _ in range(n):
                agent.update(batch)
        benchmark.extra_info["gflop_per_update"] = round(flops.get_total_flops() / n / 1e9, 3)
        assert benchmark.extra_info["gflop_per_update"] > 0
    assert torch.get_num_threads() >= 1


# (rows, in, out) of the `cpu` HACMan++ update's largest Linear layers at batch 64 (set
# abstraction over 64 x 64 x 8 neighbours and 64 x 16 x 8, propagation over 64 x 256 points),
# and a square one: the GEMM throughput an update's matmuls could reach on this core
GEMM_SHAPES = [(32768, 32, 32), (8192, 64, 64), (16384, 64, 64), (1024, 1024, 1024)]


@pytest.mark.parametrize("shape", GEMM_SHAPES, ids=["x".join(map(str, s)) for s in GEMM_SHAPES])
def test_gemm_reference(benchmark, shape):
    """fp32 x @ W.T + b of one update's shapes, forward only: the update's efficiency is its
    GFLOP per update over its time, against this throughput measured in the same run
    (`extra_info["gflop"]`: FLOPs per call)."""
    rows, n_in, n_out = shape
    g = torch.Generator().manual_seed(0)
    x = torch.randn(rows, n_in, generator=g)
    w, b = torch.randn(n_out, n_in, generator=g), torch.randn(n_out, generator=g)
    out = benchmark.pedantic(torch.nn.functional.linear, args=(x, w, b), rounds=20, warmup_rounds=2)
    benchmark.extra_info["gflop"] = 2 * rows * n_in * n_out / 1e9
    assert out.shape == (rows, n_out) and torch.isfinite(out).all()
