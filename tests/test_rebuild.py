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


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1e6


@pytest.mark.parametrize("backend", BACKENDS)
def test_rebuilding_scenes_does_not_grow_the_process(backend):
    """200 resets that each build a new scene (ten train-split episodes in turn: another object
    or scale every time) grow the process by < 2 MB once every scene has been built once. Before,
    PyBullet kept every vertex list it was given: +73 KB per rebuild, 14 MB over 200."""
    import gc

    env = SgmpEnv(backend=backend, task_options={"object": "train"}, **SMALL)
    try:
        for seed in range(40):  # every scene once (and allocator warm-up)
            env.reset(seed=seed % 10)
        objects = set()
        gc.collect()
        before = _rss_mb()
        for i in range(200):
            env.reset(seed=i % 10)
            objects.add((env.episode.object_key, env.episode.data["scale"]))
        gc.collect()
        grown = _rss_mb() - before
    finally:
        env.close()
    assert len(objects) == 10  # every reset changed the scene
    assert grown < 2.0, f"{backend}: +{grown:.2f} MB over 200 rebuilding resets"
