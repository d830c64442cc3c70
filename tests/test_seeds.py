"""Reset seeds are owned by sgmp_bench.seeds: training, in-training evaluation, the final
evaluation and demonstrations never share an episode, whatever the suite says."""

import json

import numpy as np
import pytest

from sgmp_bench.experiments.suite import DemoOptions, SuiteError, TrainOptions, load_suite
from sgmp_bench.experiments.training import train_agent
from sgmp_bench.seeds import LIMIT, PURPOSES, episode_seed, purpose_of
from sgmp_bench.toy import ToyPointEnv


def test_purposes_and_streams_are_disjoint_by_construction():
    rng = np.random.default_rng(0)
    seen = {}
    for _ in range(20000):
        purpose = PURPOSES[rng.integers(len(PURPOSES))]
        stream = 0 if purpose == "evaluation" else int(rng.integers(LIMIT))
        index = int(rng.integers(LIMIT))
        s = episode_seed(purpose, index, stream)
        assert purpose_of(s) == (purpose, stream, index)
        assert seen.setdefault(s, (purpose, stream, index)) == (purpose, stream, index)
    # the edges: the last index of one block and stream never meets the first of the next
    assert episode_seed("evaluation", LIMIT - 1) < episode_seed("training", 0, 0)
    assert episode_seed("training", LIMIT - 1, 0) < episode_seed("training", 0, 1)
    assert episode_seed("training", LIMIT - 1, LIMIT - 1) < episode_seed("validation", 0)
    # the final evaluation keeps the suites' meaning: suite.seed + episode
    assert [episode_seed("evaluation", j) for j in range(3)] == [0, 1, 2]


@pytest.mark.parametrize("bad", [dict(index=-1), dict(index=LIMIT), dict(stream=LIMIT)])
def test_out_of_range_seeds_are_refused(bad):
    args = {"index": 0, "stream": 0, **bad}
    with pytest.raises(ValueError, match="outside"):
        episode_seed("training", args["index"], args["stream"])


def test_the_final_evaluation_has_one_stream():
    with pytest.raises(ValueError, match="one stream"):
        episode_seed("evaluation", 0, stream=1)


class RecordingToy(ToyPointEnv):
    """The toy that remembers every reset seed it was given."""

    seeds: list[int] = []

    def reset(self, *, seed=None, options=None):
        RecordingToy.seeds.append(seed)
        return super().reset(seed=seed, options=options)


def test_a_trial_trains_and_validates_on_its_own_blocks(tmp_path):
    RecordingToy.seeds = []
    cfg = TrainOptions(
        steps=30, random_steps=30, eval_every=30, eval_episodes=4, checkpoint_every=30
    )
    train_agent("hacman_pp", lambda: RecordingToy(8, 8), cfg, tmp_path, {"batch_size": 8}, seed=3)
    kinds = [purpose_of(s) for s in RecordingToy.seeds]
    train = [k for k in kinds if k[0] == "training"]
    valid = [k for k in kinds if k[0] == "validation"]
    assert len(train) == 30 and len(valid) == 4 and len(train) + len(valid) == len(kinds)
    assert [k[1:] for k in train] == [(3, j) for j in range(30)]
    assert [k[1:] for k in valid] == [(0, j) for j in range(4)]
    logged = [json.loads(line)["seed"] for line in open(tmp_path / "train_episodes.jsonl")]
    assert logged == [s for s in RecordingToy.seeds if purpose_of(s)[0] == "training"]


SUITE = """
name: s
task: DoubleBin-v0
backends: [fake]
policies: [hacman_pp]
"""


@pytest.mark.parametrize(
    "extra, message",
    [
        ("seed: 4294967290\nepisodes: 10\n", "past the 4294967296 episode seeds"),
        ("train: {eval_seed: 4294967295, eval_episodes: 2}\n", "past the 4294967296"),
        ("train: {demos: {pretrain: 10}}\n", "need demonstrations"),
        ("train: {steps: 0}\n", "learn only from demonstrations"),
    ],
)
def test_suites_whose_seeds_or_demonstrations_cannot_work_are_refused(tmp_path, extra, message):
    path = tmp_path / "s.yaml"
    path.write_text(SUITE + extra)
    with pytest.raises(SuiteError, match=message):
        load_suite(path)


def test_demonstration_options_load(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SUITE + "train: {steps: 0, demos: {episodes: 5, pretrain: 20, seed: 2}}\n")
    assert load_suite(path).train.demos == DemoOptions(episodes=5, ratio=0.5, seed=2, pretrain=20)
