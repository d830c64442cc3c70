"""DoubleBin over the object splits: a drawn, scaled object per episode, on every backend."""

import numpy as np
import pytest

from sgmp_bench.env import SgmpEnv
from sgmp_bench.objects import split_objects
from sgmp_bench.tasks.doublebin import DoubleBinTask
from tests.conftest import BACKENDS

SMALL = dict(camera_size=64, n_object_points=32, n_background_points=64)


def test_split_draws_objects_and_scales():
    task = DoubleBinTask.from_options(object="unseen_category")
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(30):
        ep = task.sample(rng, ())
        seen.add(ep.object_key)
        assert ep.scene.objects == (ep.object,)
        assert 0.8 * 0.1 - 1e-6 <= ep.object.max_dimension <= 1.2 * 0.1 + 1e-6
        # the model points are the object's, at its scale
        ext = np.ptp(ep.data["model_points"], axis=0).max()
        assert ext == pytest.approx(ep.object.max_dimension, rel=0.05)
    assert seen == set(split_objects("unseen_category"))


def test_named_set_object_and_bad_options():
    ep = DoubleBinTask.from_options(object="mug_03").sample(None, ())
    assert ep.object.category == "mug" and ep.object.max_dimension == pytest.approx(0.1)
    with pytest.raises(KeyError, match="unknown object 'mug_99'"):
        DoubleBinTask.from_options(object="mug_99")
    with pytest.raises(ValueError, match="scale_range"):
        DoubleBinTask.from_options(object="train", scale_range=(1.2, 0.8))


@pytest.mark.parametrize("backend", BACKENDS)
def test_env_rebuilds_for_each_drawn_object(backend):
    env = SgmpEnv(backend=backend, task_options={"object": "unseen_instance"}, **SMALL)
    try:
        names = []
        for seed in range(4):
            obs, info = env.reset(seed=seed)
            names.append(info["object"])
            assert env.scene.objects[0] == env.object  # the engine holds the drawn object
            assert env.cloud.n_object_observed > 0
            assert obs["mask"].sum() == 32
            _, r, *_ = env.step({"primitive": 1, "point": 0, "params": np.zeros(5)})
            assert np.isfinite(r)
        assert len(set(names)) > 1
        _, again = env.reset(seed=0)
        assert again["object"] == names[0]  # the draw is the episode seed's
    finally:
        env.close()
