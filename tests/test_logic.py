"""Primitive geometry, rewards and the env's bookkeeping, exactly, on the kinematic test engine
(tests/fake_backend.py): where a primitive sends the hand and a held object, what each task pays
for a given state, in milliseconds. The physics of the same primitives is tested on the real
engines (test_primitives.py, test_tasks.py)."""

import math

import numpy as np
import pytest

from sgmp_bench import registry
from sgmp_bench.env import SgmpEnv
from sgmp_bench.primitives import PRIMITIVE_NAMES, MotionConfig, PrimitiveExecutor
from sgmp_bench.spec import SceneSpec, default_rig, yaw_quat
from sgmp_bench.tasks.base import Pose, object_pose
from tests.fake_backend import FakeBackend

POKE, GRASP, MOVE_TO, MOVE_DELTA, OPEN = range(5)
assert PRIMITIVE_NAMES[MOVE_DELTA] == "move_delta"
SMALL = dict(camera_size=48, n_object_points=32, n_background_points=96)
M = MotionConfig()


@pytest.fixture
def held(rng):
    """A fake engine whose hand holds the 5 cm cube, grasped at a random yaw in bin0."""
    scene = SceneSpec(cameras=default_rig(32, 32))
    b = FakeBackend(scene)
    ex = PrimitiveExecutor(b, scene)
    ex.reset()
    yaw = float(rng.uniform(-1.5, 1.5))
    b.set_object_pose("object", np.array([0.03, -0.12, 0.035]), np.asarray(yaw_quat(yaw)))
    res = ex.execute(
        GRASP,
        np.r_[math.sin(yaw), math.cos(yaw), 0, 0, 0],
        scene.objects[0],
        np.array([0.03, -0.12, 0.06]),
    )
    assert res.grasped
    return b, ex, scene


def test_grasp_lifts_by_d3_from_the_grasp_depth(held):
    b, ex, _ = held
    tcp, _ = b.hand_state()
    assert tcp[2] == pytest.approx(0.06 - M.grasp_depth + M.lift)
    assert ex.commanded_pose[2] == pytest.approx(tcp[2])
    assert object_pose(b, "object").pos[2] == pytest.approx(0.035 + M.lift - 0.0, abs=1e-9)


@pytest.mark.parametrize("trial", range(5))
def test_move_delta_translates_and_turns_the_held_object_exactly(held, trial):
    b, ex, scene = held
    rng = np.random.default_rng(trial)
    p = np.r_[rng.uniform(-1, 1, 3) * [1, 1, 0.3], 0.0, 1.0]
    theta = float(rng.uniform(-1.0, 1.0))
    p[3:] = math.sin(theta), math.cos(theta)
    before, start = object_pose(b, "object"), ex.commanded_pose
    ex.execute(MOVE_DELTA, p, scene.objects[0])
    after = ex.commanded_pose
    np.testing.assert_allclose(after[:3], start[:3] + M.move_delta_scale * p[:3], atol=1e-9)
    assert after[3] == pytest.approx(start[3] + theta)
    # the object turned with the hand about the TCP
    rel = before.pos - start[:3]
    c, s = math.cos(theta), math.sin(theta)
    expected = after[:3] + [c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]]
    np.testing.assert_allclose(object_pose(b, "object").pos, expected, atol=1e-9)


def test_move_to_reaches_the_grounded_point_plus_d4_offset(held):
    b, ex, scene = held
    loc = np.array([0.05, 0.12, 0.01])
    params = np.array([0.4, -0.6, 1.0, 1.0, 0.0])
    ex.execute(MOVE_TO, params, scene.objects[0], loc)
    tcp = ex.commanded_pose
    d4 = scene.objects[0].max_dimension
    np.testing.assert_allclose(tcp[:3], loc + d4 * params[:3], atol=1e-9)
    assert math.cos(tcp[3] - math.pi / 2) == pytest.approx(1.0)  # yaw atan2(1, 0)


def test_open_drops_the_object_below_and_sends_the_hand_home(held):
    b, ex, scene = held
    ex.execute(
        MOVE_TO, np.array([0.0, 0.0, 1.0, 0.0, 1.0]), scene.objects[0], np.array([0.0, 0.12, 0.01])
    )
    xy = object_pose(b, "object").pos[:2]
    res = ex.execute(OPEN, np.zeros(5), scene.objects[0])
    assert not res.grasped
    pose = object_pose(b, "object")
    np.testing.assert_allclose(pose.pos[:2], xy, atol=1e-9)  # straight down
    assert pose.pos[2] == pytest.approx(scene.bins[1].floor_z + 0.025)
    np.testing.assert_allclose(b.hand_state()[0], scene.hand.home, atol=1e-9)


def test_a_missed_grasp_reopens_and_goes_home():
    scene = SceneSpec(cameras=default_rig(32, 32))
    b = FakeBackend(scene)
    ex = PrimitiveExecutor(b, scene)
    ex.reset()
    res = ex.execute(
        GRASP, np.array([0.0, 1.0, 0, 0, 0]), scene.objects[0], np.array([0.2, 0.2, 0.06])
    )  # nothing there
    assert not res.grasped and "grasp missed" in res.notes
    tcp, width = b.hand_state()
    np.testing.assert_allclose(tcp, scene.hand.home) and width == scene.hand.finger_range


# ---- rewards, exactly --------------------------------------------------------------------
def _env(task, **opts):
    return SgmpEnv(task=task, backend="fake", task_options=opts, **SMALL)


def test_lift_cube_pays_its_staged_reward():
    env = _env("LiftCube-v0")
    try:
        env.reset(seed=0)
        task, ep, b = env.task, env.episode, env.backend
        b.teleport_hand(np.array([0.0, 0.0, 0.55, 0.0]), 0.04)
        b.set_object_pose("object", np.array([0.0, 0.0, 0.02]), np.array([1.0, 0, 0, 0]))
        out = task.evaluate(b, ep, grasped=False)
        reach = 1 - math.tanh(5 * 0.53)
        assert out.reward == pytest.approx(reach - 2.25) and not out.success
        assert out.distance == pytest.approx(0.18)
        b.set_object_pose("object", np.array([0.0, 0.0, 0.11]), np.array([1.0, 0, 0, 0]))
        b.teleport_hand(np.array([0.0, 0.0, 0.11, 0.0]), 0.02)
        out = task.evaluate(b, ep, grasped=True)
        assert out.reward == pytest.approx(1 + 0.25 + (0.11 - 0.02) / (0.2 - 0.02) - 2.25)
        b.set_object_pose("object", np.array([0.0, 0.0, 0.2]), np.array([1.0, 0, 0, 0]))
        out = task.evaluate(b, ep, grasped=True)
        assert out.success and out.reward == 0.0 and out.distance == 0.0
    finally:
        env.close()


def test_double_bin_reward_is_the_model_point_distance():
    env = _env("DoubleBin-v0")
    try:
        env.reset(seed=3)
        task, ep, b = env.task, env.episode, env.backend
        goal = ep.goal
        b.set_object_pose("object", goal.pos + [0.02, 0.0, 0.0], goal.quat)
        out = task.evaluate(b, ep, grasped=False)
        assert out.distance == pytest.approx(0.02) and out.reward == pytest.approx(-0.02)
        assert out.success  # under 3 cm
        b.set_object_pose("object", goal.pos + [0.0, 0.04, 0.0], goal.quat)
        assert not task.evaluate(b, ep, grasped=False).success
        # the goal flow of the next observation carries each object point 4 cm back in -y
        obs = env._observe()
        flow = obs["goal_flow"][obs["mask"] > 0.5]
        np.testing.assert_allclose(flow, np.tile([0.0, -0.04, 0.0], (len(flow), 1)), atol=1e-5)
    finally:
        env.close()


def test_stack_cube_succeeds_only_when_released_on_top():
    env = _env("StackCube-v0")
    try:
        env.reset(seed=1)
        task, ep, b = env.task, env.episode, env.backend
        green = object_pose(b, "green")
        on_top = Pose(green.pos + [0.01, 0.0, 0.04], green.quat)
        b.set_object_pose("object", on_top.pos, on_top.quat)
        assert task.evaluate(b, ep, grasped=False).success
        b.teleport_hand(np.array([0.0, 0.0, 0.3, 0.0]), 0.01)  # a quarter open
        held = task.evaluate(b, ep, grasped=True)
        assert not held.success and held.reward == pytest.approx(10 + 2 * 0.25 - 15)
        b.set_object_pose("object", green.pos + [0.05, 0.0, 0.04], green.quat)
        assert not task.evaluate(b, ep, grasped=False).success  # beyond 3.3 cm across
    finally:
        env.close()


# ---- the env's bookkeeping -------------------------------------------------------------------
def test_the_episode_holds_the_draw_and_the_info_names_it():
    env = _env("DoubleBin-v0", object="unseen_instance")
    try:
        keys = set()
        for seed in range(6):
            _, info = env.reset(seed=seed)
            ep = env.episode
            assert info["object"] == ep.object_key and env.object is ep.object
            assert env.scene == ep.scene and ep.goal is not None
            keys.add(ep.object_key)
            view = env.privileged()
            assert view.episode is ep and view.goal is ep.goal and not view.grasped
            np.testing.assert_allclose(view.hand_command, view.hand_measured)
        assert len(keys) > 1
    finally:
        env.close()


@pytest.mark.parametrize("task", [t for t in registry.names("task") if t != "Door-v0"])
def test_resets_are_seeded_and_episodes_truncate(task):
    env = _env(task)
    try:
        starts = []
        for seed in (5, 5, 6):
            env.reset(seed=seed)
            p = object_pose(env.backend, env.object.name)
            starts.append(np.r_[p.pos, p.quat])
        np.testing.assert_array_equal(starts[0], starts[1])
        n = env.task.episode_length
        for i in range(n):
            _, r, term, trunc, info = env.step((OPEN, 0, np.zeros(5)))  # inadmissible: no-op
            assert info["invalid"] and not term and trunc == (i == n - 1)
    finally:
        env.close()
