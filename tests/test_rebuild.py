"""History-independent engines: an episode's record depends only on its seed and
configuration, not on what the process simulated before. The env builds a fresh backend for
every new scene (SAPIEN's in-place rebuild changed 8 of 10 such episodes when two policies ran
in the other order), so the same seeds in two orders, with the scene changing between episodes,
give identical records on every engine."""

import pytest

from policies.random import RandomPolicy
from policies.scripted import ScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.evaluation import run_episode
from tests.conftest import BACKENDS

SMALL = dict(camera_size=64, n_object_points=48, n_background_points=96)
TIMES = ("wall_s", "step_wall_s")


def _records(backend: str, runs: list[tuple[str, int]]) -> dict:
    env = SgmpEnv(backend=backend, task_options={"object": "train", "episode_length": 4}, **SMALL)
    try:
        out = {}
        for policy, seed in runs:
            pol = ScriptedPolicy() if policy == "scripted" else RandomPolicy(seed)
            rec = run_episode(env, pol, seed)
            out[policy, seed] = {k: v for k, v in rec.items() if k not in TIMES}
        return out
    finally:
        env.close()


@pytest.mark.parametrize("backend", ["fake", *BACKENDS])
def test_the_same_episodes_in_another_order_give_the_same_records(backend):
    runs = [("scripted", 3), ("random", 11), ("scripted", 5), ("random", 4)]
    first, second = _records(backend, runs), _records(backend, runs[::-1])
    assert len({r["object"] for r in first.values()}) > 1  # the scene changed between episodes
    assert first == second
