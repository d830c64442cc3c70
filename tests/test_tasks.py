"""LiftCube, StackCube, PegInsertion and PickPlace on every backend: the task contract, seeded
resets, the scripted solutions succeed, doing nothing does not.

One env per (task, backend) for the whole module (SAPIEN's first render per camera costs
seconds); small clouds keep the steps cheap.
"""

import math

import numpy as np
import pytest

from policies.base import points_for
from policies.scripted import ScriptedPolicy
from sgmp_bench import registry
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.evaluation import run_episode
from sgmp_bench.primitives import PARAM_DIM, PRIMITIVE_NAMES, PRIMITIVES
from sgmp_bench.tasks.base import Outcome, object_pose
from tests.conftest import BACKENDS

SMALL = dict(camera_size=96, n_object_points=64, n_background_points=192)
TASKS = registry.names("task")  # every registered task, on every backend
CASES = [(t, b) for t in TASKS for b in BACKENDS]
FIXED_START = {"PegInsertion-v0"}  # no start randomisation (the paper's simplified variant)
MOVE_TO = PRIMITIVE_NAMES.index("move_to")


@pytest.fixture(scope="module", params=CASES, ids=[f"{t}-{b}" for t, b in CASES])
def env(request):
    task, backend = request.param
    e = SgmpEnv(task=task, backend=backend, **SMALL)
    yield e
    e.close()


def _start(env, seed):
    env.reset(seed=seed)
    p = object_pose(env.backend, env.object.name)
    return np.r_[p.pos, p.quat]


# ---- the contract ----------------------------------------------------------------------------
def test_contract_reset_and_random_valid_steps(env):
    task = env.task
    assert isinstance(task.id, str) and task.episode_length >= 1
    assert env.scene.object_label(env.object.name) >= 4
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert obs["mask"][:64].all() and not obs["mask"][64:].any()
    assert isinstance(info["success"], bool) and not info["success"]
    out = task.evaluate(env.backend, env.episode, env.grasped)
    assert isinstance(out, Outcome) and math.isfinite(out.reward) and out.reward <= 0
    rng = np.random.default_rng(0)
    for _ in range(3):
        k = int(rng.choice(np.flatnonzero(obs["valid_primitives"])))
        i = int(rng.choice(points_for(PRIMITIVES[k].grounding, obs["mask"])))
        p = rng.uniform(-1, 1, PARAM_DIM).astype(np.float32)
        obs, r, term, trunc, info = env.step({"primitive": k, "point": i, "params": p})
        assert info["invalid"] is None and info["sim_error"] is None
        assert env.observation_space.contains(obs)
        for key, space in env.observation_space.spaces.items():
            assert obs[key].shape == space.shape and obs[key].dtype == space.dtype, key
        assert math.isfinite(r) and r <= 0.0
        assert isinstance(info["success"], bool) and isinstance(term, bool)
        assert term == info["success"]
        if term or trunc:
            break


def test_inadmissible_action_is_penalised_and_not_a_success(env):
    env.reset(seed=4)
    before = env.task.evaluate(env.backend, env.episode, env.grasped)
    _, r, term, _, info = env.step({"primitive": MOVE_TO, "point": 100, "params": np.zeros(5)})
    assert info["invalid"] and not info["success"] and not term
    assert r == pytest.approx(before.reward - env.invalid_penalty, abs=1e-6)


def test_seeded_resets(env):
    a, b = _start(env, 11), _start(env, 11)
    np.testing.assert_array_equal(a, b)
    starts = np.array([_start(env, s) for s in (12, 13, 14)])
    if env.task.id in FIXED_START:
        np.testing.assert_allclose(starts, np.repeat(a[None], 3, axis=0), atol=2e-3)
    else:
        assert len({tuple(np.round(s, 4)) for s in starts}) == 3  # position or orientation


# ---- solutions -------------------------------------------------------------------------------
def test_scripted_solution_succeeds(env):
    pol = ScriptedPolicy()
    recs = [run_episode(env, pol, seed) for seed in range(100, 105)]
    wins = sum(r["success"] for r in recs)
    assert wins >= 4, [(r["seed"], r["success"], r["primitives"]) for r in recs]
    assert all(r["return"] <= 0 for r in recs)


def test_doing_nothing_does_not_succeed(env):
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        assert not info["success"]
        open_gripper = PRIMITIVE_NAMES.index("open_gripper")  # invalid while not grasped
        for _ in range(env.task.episode_length):
            _, r, term, trunc, info = env.step((open_gripper, 0, np.zeros(5)))
            assert not term and not info["success"] and r < 0
        assert trunc


# ---- task specifics --------------------------------------------------------------------------
def test_stack_cube_goal_is_on_the_green_cube():
    from sgmp_bench.tasks.stack_cube import StackCubeTask

    env = SgmpEnv(task="StackCube-v0", backend="mujoco", **SMALL)
    try:
        for seed in range(3):
            env.reset(seed=seed)
            red = object_pose(env.backend, "object")
            green = object_pose(env.backend, StackCubeTask.BASE_NAME)
            assert np.linalg.norm(red.pos[:2] - green.pos[:2]) >= 0.08
            goal = env.task.goal_pose(env.backend, env.episode)
            np.testing.assert_allclose(goal.pos, green.pos + [0, 0, 0.04])
            np.testing.assert_allclose(goal.quat, red.quat)
    finally:
        env.close()


def test_stack_cube_tolerances_and_crop():
    """ManiSkill2's success tolerances (|half_size[:2]| + 5 mm; 5 mm in height) and an observation
    cropped to the spawn square grown by 8 cm, both cubes inside it."""
    from sgmp_bench.tasks.stack_cube import StackCubeTask

    task = StackCubeTask()
    assert task.cfg.xy_tolerance == pytest.approx(0.02 * np.sqrt(2) + 0.005)
    assert task.cfg.z_tolerance == 0.005
    wide = StackCubeTask.from_options(cube_size=0.06, min_separation=0.09)
    assert wide.cfg.xy_tolerance == pytest.approx(0.03 * 2**0.5 + 0.005)
    env = SgmpEnv(task="StackCube-v0", backend="mujoco", **SMALL)
    try:
        obs, _ = env.reset(seed=0)
        pts, mask = obs["points"], obs["mask"] > 0.5
        assert np.all(np.abs(pts[:, :2]) <= 0.18 + 1e-6)
        green = object_pose(env.backend, StackCubeTask.BASE_NAME)
        near_green = np.linalg.norm(pts[~mask, :2] - green.pos[:2], axis=1) < 0.03
        assert near_green.any(), "the green cube is missing from the background points"
        assert mask.any()
    finally:
        env.close()


def test_lift_cube_needs_the_lift():
    """One grasp lifts the cube by d3 = 0.15 m: not enough; a move_delta up finishes it."""
    env = SgmpEnv(task="LiftCube-v0", backend="mujoco", **SMALL)
    try:
        obs, _ = env.reset(seed=0)
        pol = ScriptedPolicy()
        obs, r, term, _, info = env.step(pol.act(obs, env))
        assert info["grasped"] and not term and -2.25 < r < 0
        _, r, term, _, info = env.step(pol.act(obs, env))
        assert term and info["success"] and r == 0.0
    finally:
        env.close()


def test_peg_insertion_geometry_and_fixed_start():
    from sgmp_bench.tasks.peg_insertion import PegInsertionTask

    task = PegInsertionTask()
    assert task.hole_side == pytest.approx(task.cfg.peg_side + 0.01)
    boxes = {b.name: b for b in task.fixtures()}
    # the hole is the gap between the four boxes: side walls hole_side apart, top over bottom
    left, right = boxes["hole_left"], boxes["hole_right"]
    gap_y = (left.pos[1] - left.size[1] / 2) - (right.pos[1] + right.size[1] / 2)
    below, above = boxes["hole_below"], boxes["hole_above"]
    gap_z = (above.pos[2] - above.size[2] / 2) - below.size[2]
    assert gap_y == pytest.approx(task.hole_side) and gap_z == pytest.approx(task.hole_side)
    assert below.size[2] > 0 and below.pos[2] == pytest.approx(below.size[2] / 2)
    env = SgmpEnv(task="PegInsertion-v0", backend="mujoco", **SMALL)
    try:
        env.reset(seed=0)
        pose = object_pose(env.backend, "object")
        np.testing.assert_allclose(
            pose.pos, [task.cfg.peg_x, task.cfg.hole_y, task.cfg.peg_side / 2], atol=2e-3
        )
        assert task.depth(pose) < -0.1 and not task.inserted(pose)
        # the same pose, pushed 3 cm into the hole on its axis, is a success
        inside = type(pose)(task.entrance + [0.03 - task.cfg.peg_length / 2, 0, 0], pose.quat)
        assert task.inserted(inside)
    finally:
        env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_pick_place_objects_containers_and_visibility(backend):
    """Every object (drawn per episode; seeds until all four came up): it starts on the large
    bin's floor, its goal is its own container's centre, and once the scripted solution placed
    it the cameras still see it inside the container."""
    from sgmp_bench.tasks.pick_place import OBJECT_NAMES

    env = SgmpEnv(task="PickPlace-v0", backend=backend, **SMALL)
    pol = ScriptedPolicy()
    seen = set()
    try:
        for seed in range(40, 80):
            obs, _ = env.reset(seed=seed)
            task, ep = env.task, env.episode
            if ep.object_key in seen:
                continue
            seen.add(ep.object_key)
            i = OBJECT_NAMES.index(ep.object_key)
            assert task.container(ep) == task.containers[i] and env.scene.objects == (ep.object,)
            start = object_pose(env.backend, "object")
            lo, hi = task.big_bin.inner_bounds()
            assert np.all(start.pos[:2] > lo) and np.all(start.pos[:2] < hi)
            low = start.pos[2] - task.lowest_offset(ep.object, start)
            assert low == pytest.approx(task.big_bin.floor_z, abs=0.003)
            rec = run_episode(env, pol, seed)
            assert rec["success"], (ep.object_key, rec["primitives"])
            pose = object_pose(env.backend, "object")
            lo, hi = task.containers[i].inner_bounds()
            assert np.all(pose.pos[:2] > lo) and np.all(pose.pos[:2] < hi)
            assert env.cloud.n_object_observed > 0, f"{ep.object_key} not visible"
            goal = task.goal_pose(env.backend, env.episode)
            np.testing.assert_allclose(goal.pos[:2], task.containers[i].center_xy)
            np.testing.assert_allclose(goal.quat, pose.quat)
            if len(seen) == len(OBJECT_NAMES):
                break
        assert seen == set(OBJECT_NAMES)
    finally:
        env.close()


def test_pick_place_draws_the_object_per_episode():
    from sgmp_bench.tasks.pick_place import OBJECT_NAMES, PickPlaceTask

    task = PickPlaceTask()
    rng = np.random.default_rng(0)
    drawn = set()
    for _ in range(40):
        ep = task.sample(rng, ())
        drawn.add(ep.object_key)
        assert ep.object.category == ep.object_key and ep.scene.objects == (ep.object,)
    assert drawn == set(OBJECT_NAMES)
    fixed = PickPlaceTask.from_options(object="can")
    ep = fixed.sample(rng, ())
    assert ep.object_key == "can" and fixed.container(ep) == fixed.containers[2]


@pytest.mark.parametrize(
    "task, kwargs, message",
    [
        ("LiftCube-v0", {"episode_length": 0}, "episode_length"),
        ("LiftCube-v0", {"goal_height": -1.0}, "goal_height"),
        ("LiftCube-v0", {"cube_size": 0.2}, "cube_size"),
        ("StackCube-v0", {"min_separation": 0.01}, "min_separation"),
        ("StackCube-v0", {"xy_tolerance": -0.01}, "xy_tolerance"),
        ("StackCube-v0", {"spawn_half": 1.0}, "spawn_half"),
        ("PegInsertion-v0", {"clearance": -0.01}, "clearance"),
        ("PegInsertion-v0", {"insert_depth": 0.5}, "insert_depth"),
        ("PegInsertion-v0", {"episode_length": 1.5}, "episode_length"),
        ("PickPlace-v0", {"object": "cube5"}, "object must be one of"),
        ("PickPlace-v0", {"bin_margin": 0.2}, "bin_margin"),
        ("PickPlace-v0", {"container_xs": [0.0, 0.1]}, "container_xs"),
        ("PickPlace-v0", {"bin_inner": [0.3, 0.2]}, "bin_inner"),
        ("DoubleBin-v0", {"n_model_points": 2}, "n_model_points"),
        ("DoubleBin-v0", {"goal_mode": "se4"}, "goal_mode"),
        ("Door-v0", {"open_angle": 2.0}, "open_angle"),
        ("Door-v0", {"start_angle_max": 0.5}, "start_angle_max"),
        ("Door-v0", {"colour": "red"}, "unknown option"),
    ],
)
def test_bad_task_options_raise(task, kwargs, message):
    with pytest.raises(ValueError, match=message):
        registry.make_task(task, kwargs)


def test_every_option_of_a_task_can_be_set():
    """Each task's options are its Config's fields, all settable: a task built with every
    option given (at its default) equals the default one, and a changed option reaches it."""
    import dataclasses

    for name in registry.names("task"):
        cls = registry.resolve("task", name)
        default = registry.make_task(name)
        given = registry.make_task(name, default.cfg.options())
        assert given.cfg == default.cfg, name
        assert [f.name for f in dataclasses.fields(cls.Config)] == list(default.cfg.options())
    assert registry.make_task("PegInsertion-v0", {"peg_length": 0.1}).object.boxes[0].size[0] == 0.1
    bins = registry.make_task("DoubleBin-v0", {"bin_margin": 0.02})
    assert bins.cfg.bin_margin == 0.02


def test_every_task_has_a_gymnasium_id():
    import gymnasium

    import sgmp_bench

    assert set(sgmp_bench.TASK_IDS) == set(registry.names("task"))
    for task in registry.names("task"):
        spec = gymnasium.spec(f"sgmp/{task}")
        assert spec.kwargs["task"] == task
