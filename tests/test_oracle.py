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
