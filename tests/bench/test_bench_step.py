"""pytest-benchmark timings (not correctness): `make bench` writes results/bench/latest.json.

test_primitive_step[<backend>]: one round = one primitive step of the random policy on DoubleBin
with the default rig (three 128x128 cameras, 400 + 1000 points), observation included; episodes
are reset between rounds, untimed.
"""

import numpy as np
import pytest

from policies.random import RandomPolicy
from sgmp_bench.camera import PointCloudConfig, fuse_rig, make_point_cloud
from sgmp_bench.env import SgmpEnv
from tests.conftest import BACKENDS


@pytest.fixture(params=BACKENDS)
def default_env(request):
    env = SgmpEnv(backend=request.param)
    yield env
    env.close()


def test_primitive_step(benchmark, default_env):
    env, pol = default_env, RandomPolicy(0)
    state = {"obs": env.reset(seed=0)[0], "done": False, "episode": 0}

    def setup():
        if state["done"]:
            state["episode"] += 1
            state["obs"] = env.reset(seed=state["episode"])[0]
            state["done"] = False
        return (pol.act(state["obs"], env),), {}

    def step(action):
        obs, _, term, trunc, _ = env.step(action)
        state["obs"], state["done"] = obs, term or trunc

    benchmark.pedantic(step, setup=setup, rounds=60, warmup_rounds=3)
    assert state["obs"]["points"].shape == (1400, 3)


def test_rig_render(benchmark, default_env):
    env = default_env
    env.reset(seed=0)
    cams = env.scene.cameras

    def render():
        return [(c, *env.backend.render(c)) for c in cams]

    frames = benchmark(render)
    assert len(frames) == 3 and all(f[1].shape == (128, 128) for f in frames)


def test_point_cloud(benchmark, default_env):
    env = default_env
    env.reset(seed=0)
    pts, labels, _ = fuse_rig([(c, *env.backend.render(c)) for c in env.scene.cameras])
    rng = np.random.default_rng(0)
    label = env.scene.object_label("object")
    pc = benchmark(make_point_cloud, pts, labels, label, PointCloudConfig(), rng)
    assert pc.n_object_observed > 0
