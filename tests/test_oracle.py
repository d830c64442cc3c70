"""The scripted oracle solves DoubleBin through the primitive interface; random does not."""

import numpy as np
import pytest

from policies.random import RandomPolicy
from policies.scripted import ScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.evaluation import run_episode


@pytest.fixture(scope="module")
def env():
    e = SgmpEnv(backend="mujoco")
    yield e
    e.close()


def test_scripted_oracle_places_and_releases(env):
    pol = ScriptedPolicy()
    successes, released = 0, 0
    for seed in range(500, 512):
        rec = run_episode(env, pol, seed)
        successes += rec["success"]
        if rec["success"] and rec["primitives"][-1] == "move_to":
            # success came while holding the object at the goal: it must survive the release
            obs = env._observe()
            _, _, _, _, info = env.step(pol.act(obs, env))
            released += info["success"] and not info["grasped"]
        else:
            released += rec["success"]
    assert successes >= 10, f"oracle success {successes}/12"
    assert released >= 10, f"oracle success after release {released}/12"


def test_random_policy_rarely_succeeds(env):
    pol = RandomPolicy(0)
    recs = [run_episode(env, pol, seed) for seed in range(600, 606)]
    assert sum(r["success"] for r in recs) <= 1
    assert all(np.isfinite(r["return"]) for r in recs)


@pytest.mark.parametrize("obj", ["cube5", "train", "unseen_category"])
def test_a_missed_grasp_is_not_repeated_from_the_same_state(obj):
    """The planners are deterministic: from an unchanged state a missed grasp came back ten
    times (a cube 1.2 cm from a bin wall; bowls). After a miss the DoubleBin oracle plans
    another grasp, and another after that; once the object has moved, or after reset, it plans
    from scratch again."""
    import dataclasses

    from policies.oracles import DoubleBinOracle
    from policies.planning import GRASP, _same_grasp, grasp_of

    env = SgmpEnv(
        task="DoubleBin-v0",
        backend="fake",
        task_options={"object": obj},
        camera_size=64,
        n_object_points=200,
        n_background_points=300,
    )
    try:
        for seed in range(2):
            obs, _ = env.reset(seed=seed)
            view, pts = env.privileged(), obs["points"]
            oracle = DoubleBinOracle()
            tried = []
            for _ in range(3):  # each act sees the same state: the grasp before it missed
                a = oracle.act(obs, view)
                assert a["primitive"] == GRASP
                g = grasp_of(a, pts)
                assert not any(_same_grasp(*g, *h) for h in tried), (obj, seed, len(tried))
                tried.append(g)
            moved = dataclasses.replace(
                view,
                object_pose=dataclasses.replace(
                    view.object_pose, pos=view.object_pose.pos + [0.0, 0.0, 0.01]
                ),
            )
            first = oracle.act(obs, moved)  # 1 cm higher: nothing missed from this pose yet
            oracle.reset()
            assert _same_grasp(*grasp_of(oracle.act(obs, view), pts), *tried[0])
            fresh = DoubleBinOracle().act(obs, moved)
            assert (first["point"], list(first["params"])) == (
                fresh["point"],
                list(fresh["params"]),
            )
    finally:
        env.close()
