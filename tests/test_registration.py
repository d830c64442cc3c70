"""Registration-based goal flow: open3d RANSAC + ICP recovers the goal transform."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from policies.scripted import FlowScriptedPolicy
from sgmp_bench import registration as reg
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.evaluation import run_episode
from sgmp_bench.objects import surface_points
from sgmp_bench.spec import BoxSpec, ObjectSpec
from sgmp_bench.tasks.base import Pose

# an L with a post at one end: no rotational symmetry, so only the true transform fits
L_SHAPE = ObjectSpec(
    "object",
    (
        BoxSpec("a", (0.08, 0.03, 0.03)),
        BoxSpec("b", (0.03, 0.05, 0.03), (0.025, 0.04, 0.0)),
        BoxSpec("c", (0.02, 0.02, 0.04), (-0.03, 0.0, 0.035)),
    ),
)


def _pose(rng) -> Pose:
    x, y, z, w = Rotation.random(random_state=rng).as_quat()
    return Pose(rng.uniform(-0.2, 0.2, 3), np.array([w, x, y, z]))


def test_kabsch_is_exact():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3))
    a, b = _pose(rng), _pose(rng)
    t = reg.kabsch(a.apply(p), b.apply(p))
    assert np.allclose(t, reg.true_transform(a, b), atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_register_recovers_an_asymmetric_object(seed):
    rng = np.random.default_rng(seed)
    model = surface_points(L_SHAPE, 2048, np.random.default_rng(7))
    now, goal = _pose(rng), _pose(rng)
    seen = now.apply(surface_points(L_SHAPE, 1500, rng))  # another sample: no shared points
    res = reg.register(seen, goal.apply(model))
    err = reg.error(res.transform, now, goal, model)
    assert err.rotation_deg < 3.0 and err.translation_m < 0.003 and err.adds_m < 0.002
    flow = reg.registered_flow(seen, res.transform)
    true_flow = reg.registered_flow(seen, reg.true_transform(now, goal))
    assert np.abs(flow - true_flow).max() < 0.006


def test_too_few_points_is_a_clear_error():
    with pytest.raises(ValueError, match="at least 5 points"):
        reg.register(np.zeros((3, 3)), np.random.default_rng(0).normal(size=(100, 3)))


def test_env_registration_flow_and_flow_oracle():
    kw = dict(n_object_points=64, n_background_points=128, camera_size=96)
    env = SgmpEnv(backend="mujoco", goal_flow="registration", **kw)
    try:
        obs, info = env.reset(seed=0)
        r = info["registration"]
        # the cube is symmetric: the estimate may be a symmetric twin, but the surfaces coincide
        assert r["adds_m"] < 0.005 and r["fitness"] > 0.5
        assert np.any(obs["goal_flow"][obs["mask"] > 0.5])
        rec = run_episode(env, FlowScriptedPolicy(), seed=0)
        assert rec["registration"] and all("rotation_deg" in x for x in rec["registration"])
    finally:
        env.close()
    gt = SgmpEnv(backend="mujoco", **kw)
    try:
        recs = [run_episode(gt, FlowScriptedPolicy(), seed) for seed in range(4)]
        assert sum(r["success"] for r in recs) >= 3  # ground-truth flow: the oracle's own goal
        assert "registration" not in recs[0]
    finally:
        gt.close()
