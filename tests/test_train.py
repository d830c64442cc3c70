"""The shared training loop: a known-optimum toy task, checkpoints, interruption and resume."""

import csv
import json
import os
import signal

import pytest
import torch

from sgmp_bench.experiments.suite import TrainOptions
from sgmp_bench.experiments.training import TrainingInterrupted, evaluate_agent, train_agent
from sgmp_bench.toy import ToyPointEnv

# norm "none": with the default BatchNorm HACMan++ needs ~3600 steps on this 16-point toy (0.89
# held-out success, measured), too long for a unit test; BatchNorm is exercised by the agents'
# tests (tests/test_agents.py) and the learning suites
TOY_HYPER = {
    "norm": "none",
    "lr": 1e-3,
    "batch_size": 32,
    "actor_update_interval": 2,
    "target_update_interval": 1,
    "tau": 0.01,
}


@pytest.fixture
def one_thread():
    """Tiny networks run faster on one thread (less dispatch overhead); as trials do in suites."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_hacman_pp_solves_the_toy_task(tmp_path, one_thread):
    cfg = TrainOptions(
        steps=1200,
        random_steps=100,
        updates_per_step=1,
        eval_every=600,
        eval_episodes=50,
        checkpoint_every=1200,
    )
    agent = train_agent(
        "hacman_pp",
        lambda: ToyPointEnv(8, 8, 0.05),
        cfg,
        tmp_path,
        TOY_HYPER,
        seed=0,
        progress=False,
    )
    result = evaluate_agent(agent, ToyPointEnv(8, 8, 0.05), 200, seed0=555)
    # measured 0.94 (seeds 1 and 2: 0.905, 0.92); random actions ~0.1
    assert result["success_rate"] >= 0.85, result
    rows = list(csv.DictReader(open(tmp_path / "curve.csv")))
    assert [int(float(r["step"])) for r in rows] == [600, 1200]
    assert not (tmp_path / "curve.png").exists()  # plots are the report's
    assert any(p.name.startswith("events") for p in (tmp_path / "tb").iterdir())


class InterruptingToy(ToyPointEnv):
    """Sends this process SIGINT at its `at`-th step, as Ctrl-C would."""

    def __init__(self, at: int | None):
        super().__init__(8, 8)
        self.at = at
        self.calls = 0

    def step(self, action):
        self.calls += 1
        if self.calls == self.at:
            os.kill(os.getpid(), signal.SIGINT)
        return super().step(action)


def test_interrupt_and_resume_continue_the_same_run(tmp_path):
    cfg = TrainOptions(
        steps=60, random_steps=10, eval_every=20, eval_episodes=3, checkpoint_every=20
    )
    hyper = {"batch_size": 8}
    # what the run must restore (the default handler, or SIG_IGN when pytest itself was started
    # with SIGINT ignored, e.g. under nohup)
    before = signal.getsignal(signal.SIGINT)
    ref = train_agent(
        "pdqn", lambda: InterruptingToy(None), cfg, tmp_path / "ref", hyper, progress=False
    )
    with pytest.raises(TrainingInterrupted, match="step 35"):
        train_agent(
            "pdqn", lambda: InterruptingToy(35), cfg, tmp_path / "run", hyper, progress=False
        )
    assert not (tmp_path / "run" / "done.json").exists()
    assert signal.getsignal(signal.SIGINT) is before  # handler restored
    resumed = train_agent(
        "pdqn",
        lambda: InterruptingToy(None),
        cfg,
        tmp_path / "run",
        hyper,
        resume=True,
        progress=False,
    )
    assert json.loads((tmp_path / "run" / "done.json").read_text())["step"] == 60
    assert resumed.updates == ref.updates
    steps = [int(float(r["step"])) for r in csv.DictReader(open(tmp_path / "run" / "curve.csv"))]
    assert steps == [20, 40, 60]


class TruncatingToy(ToyPointEnv):
    """The toy whose one-step episodes end by the time limit (truncated), never terminated."""

    def step(self, action):
        obs, r, _, _, info = super().step(action)
        return obs, r, False, True, info


@pytest.mark.parametrize("truncation, expected", [("bootstrap", 0.0), ("terminal", 1.0)])
def test_truncation_option_sets_the_stored_done_flag(tmp_path, one_thread, truncation, expected):
    import numpy as np

    cfg = TrainOptions(
        steps=12,
        random_steps=12,
        eval_every=12,
        eval_episodes=1,
        checkpoint_every=12,
        truncation=truncation,
    )
    train_agent("hacman_pp", lambda: TruncatingToy(8, 8), cfg, tmp_path, TOY_HYPER, progress=False)
    latest = (tmp_path / "checkpoints" / "latest").read_text().strip()
    with np.load(tmp_path / "checkpoints" / latest / "buffer.npz") as buf:
        done = buf["done"][: int(buf["size"])]
    assert len(done) == 12 and np.all(done == expected)


def test_tensorboard_gets_training_episodes_and_the_configuration(tmp_path, one_thread):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = TrainOptions(
        steps=40, random_steps=10, eval_every=40, eval_episodes=2, checkpoint_every=40
    )
    train_agent(
        "hacman_pp", lambda: ToyPointEnv(8, 8), cfg, tmp_path, TOY_HYPER, seed=0, progress=False
    )
    acc = EventAccumulator(str(tmp_path / "tb"))
    acc.Reload()
    tags = acc.Tags()
    returns = acc.Scalars("train/episode_return")
    assert len(returns) == 40  # the toy is one step long: one episode per step
    assert {e.value for e in acc.Scalars("train/episode_success")} <= {0.0, 1.0}
    assert "eval/success_rate" in tags["scalars"]
    (text,) = acc.Tensors("config/text_summary")
    config = text.tensor_proto.string_val[0].decode()
    assert '"lr": 0.001' in config and '"steps": 40' in config and '"norm": "none"' in config


def test_a_full_ring_buffer_loads_into_a_larger_one_oldest_first(tmp_path):
    """A trial trained further gets a larger buffer: the saved ring (wrapped) is unrolled, so
    the next row goes after the newest and none of the old rows is overwritten."""
    import numpy as np

    from policies.common import ReplayBuffer

    obs = {"pos": np.zeros((4, 3), np.float16)}
    small = ReplayBuffer(5, 2)
    for r in range(7):  # 7 rows into 5: rows 2..6 kept, the ring's write position at 2
        small.add(obs, 0, 0, np.zeros(2), float(r), False, obs)
    small.save(tmp_path / "b.npz")
    big = ReplayBuffer(10, 2)
    big.load(tmp_path / "b.npz")
    assert big.size == 5 and big.pos == 5
    assert big.store["reward"][:5].tolist() == [2.0, 3.0, 4.0, 5.0, 6.0]
    big.add(obs, 0, 0, np.zeros(2), 7.0, False, obs)
    assert big.store["reward"][:6].tolist() == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    same = ReplayBuffer(5, 2)  # an ordinary resume: the ring as it was
    same.load(tmp_path / "b.npz")
    assert same.pos == 2 and same.store["reward"].tolist() == small.store["reward"].tolist()
