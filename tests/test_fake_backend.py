"""The kinematic test engine (tests/fake_backend.py) against the real ones: it follows the Backend
protocol, renders what MuJoCo renders (random cameras, every task's scene), and holds and drops
objects the way the primitives expect, so tests of the layers above it can trust it."""

import dataclasses

import numpy as np
import pytest

from sgmp_bench import registry
from sgmp_bench.backend import Backend
from sgmp_bench.env import SgmpEnv
from sgmp_bench.grasp import is_grasped
from sgmp_bench.primitives import PrimitiveExecutor
from sgmp_bench.spec import CameraSpec, SceneSpec, default_rig, yaw_quat
from tests.fake_backend import FakeBackend

FAKE_TASKS = [t for t in registry.names("task") if t != "Door-v0"]  # no articulations


def _random_camera(rng, name="cam") -> CameraSpec:
    az, el = rng.uniform(0, 2 * np.pi), rng.uniform(0.35, 1.3)
    r = rng.uniform(0.6, 1.2)
    pos = r * np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
    look = np.r_[rng.uniform(-0.1, 0.1, 2), 0.0]
    size = int(rng.integers(48, 112))
    return CameraSpec(
        name, tuple(pos), tuple(look), width=size, height=size, fovy_deg=rng.uniform(35, 60)
    )


def test_fake_follows_the_backend_protocol():
    b = FakeBackend(SceneSpec(cameras=default_rig(32, 32)))
    assert isinstance(b, Backend) and b.timestep == SceneSpec().physics.timestep
    snap = b.save_state()
    b.set_object_pose("object", np.array([0.1, 0.1, 0.3]), np.asarray(yaw_quat(0.5)))
    b.step(1)  # nothing holds it: it drops onto the bin floor
    pos, quat = b.get_object_pose("object")
    assert pos[2] == pytest.approx(SceneSpec().bins[1].floor_z + 0.025, abs=1e-6)
    assert abs(quat[0]) == pytest.approx(np.cos(0.25), abs=1e-6)
    b.restore_state(snap)
    assert b.get_object_pose("object")[0][2] == pytest.approx(0.025)
    with pytest.raises(KeyError, match="no object named 'nope'"):
        b.get_object_pose("nope")


@pytest.mark.parametrize("task", registry.names("task"))
def test_fake_renders_what_mujoco_renders(task):
    """Each task's scene after a reset on MuJoCo, copied into the fake (same object poses),
    seen from random cameras: the same labels at >= 99.5% of the pixels, depth within 1 mm."""
    if task == "Door-v0":
        with pytest.raises(NotImplementedError, match="no articulations"):
            SgmpEnv(task=task, backend="fake")
        return
    rng = np.random.default_rng(sum(map(ord, task)))
    env = SgmpEnv(task=task, backend="mujoco", camera_size=32)
    try:
        env.reset(seed=int(rng.integers(1000)))
        poses = {o.name: env.backend.get_object_pose(o.name) for o in env.scene.objects}
        scene = dataclasses.replace(
            env.scene, cameras=tuple(_random_camera(rng, f"cam{i}") for i in range(4))
        )
    finally:
        env.close()
    real, fake = registry.resolve("backend", "mujoco")(scene), FakeBackend(scene)
    try:
        hand = np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.2, 0.3), rng.uniform(-3, 3)])
        for b in (real, fake):
            for name, (pos, quat) in poses.items():
                b.set_object_pose(name, pos, quat)
            b.teleport_hand(hand, 0.02)  # the hand in view, too
        for cam in scene.cameras:
            d_real, s_real = real.render(cam)
            d_fake, s_fake = fake.render(cam)
            assert d_fake.shape == d_real.shape and d_fake.dtype == np.float32
            agree = float(np.mean(s_real == s_fake))
            assert agree >= 0.995, (cam, agree)
            both = (d_real > 0) & (d_fake > 0) & (s_real == s_fake)
            assert np.median(np.abs(d_real[both] - d_fake[both])) < 1e-3
    finally:
        real.close()


def test_fake_grasps_carries_and_drops():
    scene = SceneSpec(cameras=default_rig(32, 32))
    b = FakeBackend(scene)
    ex = PrimitiveExecutor(b, scene)
    ex.reset()
    obj = scene.objects[0]
    b.set_object_pose("object", np.array([0.0, -0.135, 0.035]), np.asarray(yaw_quat(0.3)))
    b.step(1)
    top = np.array([0.0, -0.135, 0.06])
    res = ex.execute(1, np.array([np.sin(0.3), np.cos(0.3), 0, 0, 0]), obj, top)
    assert res.grasped and is_grasped(b, obj) and b.in_contact("left_pad", "object")
    held, _ = b.get_object_pose("object")
    assert held[2] > 0.15  # lifted by d3
    ex.execute(3, np.array([0.0, 1.0, 0.0, 0.0, 1.0]), obj)  # move_delta +10 cm in y
    assert b.get_object_pose("object")[0][1] == pytest.approx(-0.035, abs=1e-6)
    ex.execute(4, np.zeros(5), obj)  # open: it drops back onto the bin's floor
    assert not is_grasped(b, obj) and not b.in_contact("object", "table")
    assert b.in_contact("object", "bin0")
    pos, _ = b.get_object_pose("object")
    assert pos[2] == pytest.approx(scene.bins[0].floor_z + 0.025, abs=1e-6)


@pytest.mark.parametrize("task", FAKE_TASKS)
def test_scripted_solutions_succeed_on_the_fake(task):
    from policies.scripted import ScriptedPolicy
    from sgmp_bench.experiments.evaluation import run_episode

    env = SgmpEnv(
        task=task, backend="fake", camera_size=48, n_object_points=32, n_background_points=96
    )
    try:
        recs = [run_episode(env, ScriptedPolicy(), seed) for seed in range(4)]
        assert all(r["success"] for r in recs), [r["primitives"] for r in recs]
    finally:
        env.close()
