"""The gymnasium env: spaces, determinism, inadmissible and malformed actions."""

import gymnasium
import numpy as np
import pytest

import sgmp_bench  # noqa: F401  (registers the gymnasium ids)
from policies.random import RandomPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.primitives import PRIMITIVE_NAMES
from sgmp_bench.spec import viewer_camera
from sgmp_bench.tasks.base import object_pose
from tests.conftest import BACKENDS

SMALL = dict(camera_size=96, n_object_points=64, n_background_points=192)


@pytest.fixture(scope="module", params=BACKENDS)
def env(request):
    """One env per backend for the module: SAPIEN's first render compiles shaders (seconds)."""
    e = SgmpEnv(backend=request.param, **SMALL)
    yield e
    e.close()


def _rollout(env, seed, steps=4):
    obs, _ = env.reset(seed=seed)
    pol = RandomPolicy(seed)
    out = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(pol.act(obs, env))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return out, rewards


def test_observation_matches_its_space(env):
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["mask"][:64].all() and not obs["mask"][64:].any()
    assert np.all(obs["goal_flow"][64:] == 0) and np.any(obs["goal_flow"][:64] != 0)
    assert obs["valid_primitives"].tolist() == [1, 1, 0, 0, 0]
    assert info["distance"] > 0.1 and not info["success"]


def test_goal_flow_points_to_the_goal_pose(env):
    obs, _ = env.reset(seed=1)
    pose, goal = object_pose(env.backend, "object"), env.episode.goal
    moved = obs["points"][:64] + obs["goal_flow"][:64]
    # flowed points are the observed points carried rigidly to the goal pose
    assert np.allclose(goal.inverse_apply(moved), pose.inverse_apply(obs["points"][:64]), atol=1e-5)


def test_same_seed_same_rollout(env):
    """An episode repeated in the same process is its first run exactly, whatever ran between:
    SAPIEN's scene kept contact and solver caches across a restored state, and seed 1 drifted
    by micrometres after a grasp."""
    for seed in range(6):
        _same_rollout_twice(env, seed)


def _same_rollout_twice(env, seed):
    a, ra = _rollout(env, seed)
    b, rb = _rollout(env, seed)
    assert ra == rb, seed
    for oa, ob in zip(a, b, strict=True):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])


def test_different_seeds_different_starts(env):
    starts = set()
    for seed in range(4):
        env.reset(seed=seed)
        starts.add(tuple(np.round(object_pose(env.backend, "object").pos, 4)))
    assert len(starts) == 4


def test_inadmissible_primitive_is_a_penalised_no_op(env):
    obs, info = env.reset(seed=2)
    before = object_pose(env.backend, "object").pos
    move_to = PRIMITIVE_NAMES.index("move_to")
    obs2, r, term, trunc, info2 = env.step(
        {"primitive": move_to, "point": 100, "params": np.zeros(5)}
    )
    assert "not valid while not grasped" in info2["invalid"]
    assert np.allclose(object_pose(env.backend, "object").pos, before)
    assert r == pytest.approx(-info["distance"] - env.invalid_penalty)
    grasp = PRIMITIVE_NAMES.index("grasp")
    _, _, _, _, info3 = env.step({"primitive": grasp, "point": 100, "params": np.zeros(5)})
    assert "needs an object point" in info3["invalid"]


@pytest.mark.parametrize(
    "action, message",
    [
        ({"primitive": 7, "point": 0, "params": np.zeros(5)}, "primitive index 7"),
        ({"primitive": 0, "point": 10_000, "params": np.zeros(5)}, "point index 10000"),
        ({"primitive": 0, "point": 0, "params": np.zeros(3)}, "shape"),
        ({"primitive": 0, "point": 0, "params": np.array([np.nan, 0, 0, 0, 0])}, "finite"),
        ({"primitive": 0, "params": np.zeros(5)}, "lacks keys"),
        # ids are integers: a float, a string or a bool is refused, not truncated or cast
        ({"primitive": 1.7, "point": 0, "params": np.zeros(5)}, "primitive must be an integer"),
        ({"primitive": 0, "point": 0.9, "params": np.zeros(5)}, "point must be an integer"),
        ({"primitive": 0, "point": "3", "params": np.zeros(5)}, "point must be an integer"),
        ({"primitive": 0, "point": True, "params": np.zeros(5)}, "point must be an integer"),
        ({"primitive": 0, "point": 0, "params": ["a"] * 5}, "params must be 5 numbers"),
        ("grasp", "a dict"),
    ],
)
def test_malformed_actions_raise_clear_errors(env, action, message):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_numpy_integer_ids_are_actions(env):
    obs, _ = env.reset(seed=0)
    poke = PRIMITIVE_NAMES.index("poke")
    i = np.int64(np.flatnonzero(obs["mask"] > 0.5)[0])
    _, _, _, _, info = env.step({"primitive": np.array(poke), "point": i, "params": np.zeros(5)})
    assert info["primitive"] == "poke" and info["invalid"] is None


@pytest.mark.parametrize("backend", BACKENDS)
def test_use_after_close_is_refused_alike_on_every_engine(backend):
    e = SgmpEnv(backend=backend, **SMALL)
    obs, _ = e.reset(seed=0)
    e.close()
    e.close()  # closing twice is harmless
    with pytest.raises(RuntimeError, match="after close"):
        e.step({"primitive": 0, "point": 0, "params": np.zeros(5)})
    with pytest.raises(RuntimeError, match="after close"):
        e.reset(seed=0)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"camera_size": 0}, ValueError, "camera_size must be >= 1"),
        ({"n_object_points": 0}, ValueError, "n_object_points must be >= 1"),
        ({"n_background_points": -5}, ValueError, "n_background_points must be >= 1"),
        ({"n_object_points": 64.5}, TypeError, "n_object_points must be an integer"),
        ({"invalid_penalty": float("nan")}, ValueError, "invalid_penalty must be finite"),
    ],
)
def test_bad_env_arguments_are_named(kwargs, error, message):
    with pytest.raises(error, match=message):
        gymnasium.make("sgmp/DoubleBin-v0", backend="fake", **{**SMALL, **kwargs})
    with pytest.raises(error, match=message):
        SgmpEnv(backend="fake", **{**SMALL, **kwargs})


def test_episode_truncates_at_its_length(env):
    env.reset(seed=3)
    open_gripper = PRIMITIVE_NAMES.index("open_gripper")
    for i in range(10):
        _, _, term, trunc, _ = env.step((open_gripper, 0, np.zeros(5)))
        assert not term
        assert trunc == (i == 9)


def test_gymnasium_make_and_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("sgmp/DoubleBin-v0", backend="mujoco", **SMALL)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_every_task_id_carries_its_horizon_and_time_limit_truncates():
    from sgmp_bench import registry

    for name in registry.names("task"):
        spec = gymnasium.spec(f"sgmp/{name}")
        assert spec.max_episode_steps == registry.make_task(name).episode_length, name
    open_gripper = PRIMITIVE_NAMES.index("open_gripper")  # inadmissible at reset: no physics
    for limit in (None, 2, 5):  # LiftCube's own horizon is 3
        kw = {} if limit is None else {"max_episode_steps": limit}
        env = gymnasium.make("sgmp/LiftCube-v0", backend="mujoco", **SMALL, **kw)
        try:
            env.reset(seed=0)
            n = 0
            while True:
                _, _, term, trunc, info = env.step((open_gripper, 0, np.zeros(5)))
                n += 1
                assert info["elapsed_steps"] == n and info["is_success"] is False
                if term or trunc:
                    break
            assert not term and n == (limit or 3)
        finally:
            env.close()
    env = gymnasium.make(
        "sgmp/LiftCube-v0", backend="mujoco", task_options={"episode_length": 4}, **SMALL
    )
    try:
        with pytest.raises(ValueError, match="pass max_episode_steps=4"):
            env.reset(seed=0)
    finally:
        env.close()


def test_a_simulation_blow_up_ends_the_episode_as_a_failure(monkeypatch):
    env = SgmpEnv(backend="mujoco", **SMALL)
    try:
        env.reset(seed=0)
        real = env.backend.get_object_pose

        def exploded(name):
            pos, quat = real(name)
            return np.full(3, np.nan), quat

        monkeypatch.setattr(env.backend, "get_object_pose", exploded)
        poke = PRIMITIVE_NAMES.index("poke")
        obs, reward, term, trunc, info = env.step((poke, 0, np.zeros(5)))
        assert term and not info["success"] and "not finite" in info["sim_error"]
        assert env.observation_space.contains(obs)
    finally:
        env.close()


@pytest.mark.parametrize("name", BACKENDS)
def test_se3_goal_is_a_resting_pose_in_the_other_bin(name):
    env = SgmpEnv(backend=name, task_options={"goal_mode": "se3"}, **SMALL)
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            start = object_pose(env.backend, "object")
            goal = env.episode.goal
            start_bin = int(start.pos[1] > 0)  # bin0 lies at -y, bin1 at +y
            other = env.scene.bins[1 - start_bin]
            lo, hi = other.inner_bounds()
            assert np.all(goal.pos[:2] > lo) and np.all(goal.pos[:2] < hi)
            # a 5 cm cube at rest on a face: its centre is half an edge above the floor
            assert goal.pos[2] == pytest.approx(other.floor_z + 0.025, abs=0.003)
            # sampling the goal (a drop in the other bin, then a state restore) left the cube
            # resting in its start bin
            own = env.scene.bins[start_bin]
            lo, hi = own.inner_bounds()
            assert np.all(start.pos[:2] > lo) and np.all(start.pos[:2] < hi)
            assert start.pos[2] == pytest.approx(own.floor_z + 0.025, abs=0.003)
            assert env.task.distance(env.episode, start) > 0.1
    finally:
        env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_record_video_writes_a_playable_video_on_every_engine(backend, tmp_path):
    """gymnasium.make(..., render_mode="rgb_array") + RecordVideo, as a researcher would."""
    import imageio.v3 as iio
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make("sgmp/LiftCube-v0", backend=backend, render_mode="rgb_array", **SMALL)
    env = RecordVideo(
        env, str(tmp_path / "video"), episode_trigger=lambda i: True, disable_logger=True
    )
    try:
        env.reset(seed=0)
        frame = env.render()
        size = viewer_camera().width  # the viewer's, not the rig's (96 here)
        assert frame.shape == (size, size, 3) and frame.dtype == np.uint8
        obj = (frame[..., 0] > 100) & (frame[..., 1] < 80) & (frame[..., 2] < 100)  # its red
        assert 5 < obj.sum() < frame.shape[0] * frame.shape[1] // 4
        done, n = False, 1
        while not done:  # open_gripper is inadmissible until a grasp: quick steps
            _, _, term, trunc, _ = env.step((PRIMITIVE_NAMES.index("open_gripper"), 0, np.zeros(5)))
            done, n = term or trunc, n + 1
    finally:
        env.close()
    (video,) = (tmp_path / "video").glob("*.mp4")
    frames = iio.imread(video)
    assert frames.shape[0] == n and frames.shape[-1] == 3


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_viewer_stays_put_and_marks_the_goal_on_every_engine(backend):
    """render() films through its own camera: camera randomisation moves the rig, not it; the
    goal (the object's surface at its goal pose, in the other bin) is drawn in magenta where the
    viewer sees it."""
    from sgmp_bench.camera import project
    from sgmp_bench.randomization import RandomizeOptions

    jitter = RandomizeOptions(camera_position=0.05, camera_rotation=5.0)
    env = SgmpEnv(
        "DoubleBin-v0",
        backend=backend,
        task_options={"object": "cube5", "goal_mode": "se2"},
        render_mode="rgb_array",
        randomize=jitter,
        **SMALL,
    )
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            viewer = next(c for c in env.scene.cameras if c.name == "viewer")
            assert viewer == viewer_camera() and env.scene.cameras[0] != env.cameras[0]
            frame = env.render()
            mark = np.argwhere(np.all(frame == (255, 0, 255), axis=-1))  # (row, col)
            assert len(mark) > 20, len(mark)
            uv, _ = project(env.episode.goal.pos[None], viewer)
            centre = mark.mean(0)[::-1]  # (u, v) of the marked pixels
            assert np.linalg.norm(centre - uv[0]) < 8, (centre, uv[0])
    finally:
        env.close()


def test_depth_render_and_render_mode_checks():
    env = SgmpEnv("LiftCube-v0", backend="mujoco", render_mode="depth_array", **SMALL)
    try:
        env.reset(seed=0)
        depth = env.render()
        size = viewer_camera().width
        assert depth.shape == (size, size) and depth.dtype == np.float32 and depth.max() > 0.1
    finally:
        env.close()
    with pytest.raises(ValueError, match="render_mode must be one of"):
        SgmpEnv("LiftCube-v0", backend="mujoco", render_mode="human", **SMALL)


def test_action_mask_is_exactly_the_admissible_pairs(env):
    """info["action_mask"] marks a pair iff the env would execute it (not a penalised no-op),
    checked for every primitive and point in a not-grasped and a grasped state; and actions
    drawn by sample_admissible are always executed, where action_space.sample() mostly is not."""
    _, info = env.reset(seed=3)
    seen_grasped = False
    rng = np.random.default_rng(0)
    for _ in range(4):
        mask = info["action_mask"]
        assert mask.shape == (len(PRIMITIVE_NAMES), env.n_points) and mask.dtype == bool
        assert np.array_equal(mask, env.action_mask())
        for k in range(len(PRIMITIVE_NAMES)):
            for i in range(env.n_points):
                assert mask[k, i] == (env._inadmissible(k, i) is None), (k, i)
        seen_grasped |= env.grasped
        action = env.sample_admissible(rng)
        assert mask[action["primitive"], action["point"]]
        _, _, term, trunc, info = env.step(action)
        assert info["invalid"] is None
        if term or trunc:
            break
    if not seen_grasped:  # the grasped state's mask: after a grasp that holds, only the rest
        env.reset(seed=3)
        env.grasped = True
        m = env.action_mask()
        assert not m[PRIMITIVE_NAMES.index("grasp")].any() and m.any()
    env.reset(seed=4)
    drawn = [env.action_space.sample() for _ in range(200)]
    admissible = np.mean([env.action_mask()[a["primitive"], a["point"]] for a in drawn])
    assert admissible < 0.5  # why the sampler exists


def test_gymnasium_make_works_in_a_fresh_interpreter_without_the_import(tmp_path):
    """The setup's .pth hook (sgmp_bench.gym_hook): gymnasium alone finds sgmp/<Task>-v0, and
    an interpreter that never imports gymnasium imports neither it nor sgmp_bench."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "assert 'gymnasium' not in sys.modules and 'sgmp_bench' not in sys.modules\n"
        "import gymnasium\n"
        "env = gymnasium.make('sgmp/LiftCube-v0', backend='mujoco', camera_size=48,\n"
        "                     n_object_points=16, n_background_points=32)\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs['points'].shape, env.spec.max_episode_steps)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "SGMP_BENCH_PLUGINS"}
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split("\n")[0] == "(48, 3) 3"
    res = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; print('gymnasium' in sys.modules, 'sgmp_bench' in sys.modules)",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.stdout.strip() == "False False"


@pytest.mark.parametrize("backend", BACKENDS)
def test_rgb_frames_are_lit_and_film_the_hand_during_primitives(backend, tmp_path):
    """rgb_array is a lit picture (shaded by the surfaces' normals: surfaces of one label at one
    depth, a bin's wall and its floor, differ in colour, where `segmentation`'s flat colours
    darkened with depth cannot), the same view on every engine; rgb_array_list films the
    motion, so a clip of a DoubleBin oracle episode (sgmp_bench.wrappers.RecordVideo: gymnasium's
    keeps one frame of each step's list) has >= 5 frames per primitive, and the hand (blue) is
    in the frames of a grasp."""
    import imageio.v3 as iio

    from sgmp_bench import registry
    from sgmp_bench.wrappers import RecordVideo

    kw = dict(task_options={"object": "cube5", "goal_mode": "se2"}, **SMALL)
    flat = SgmpEnv("DoubleBin-v0", backend=backend, render_mode="segmentation", **kw)
    lit = SgmpEnv("DoubleBin-v0", backend=backend, render_mode="rgb_array", **kw)
    try:
        flat.reset(seed=1)
        lit.reset(seed=1)
        a, b = flat.render(), lit.render()
        depth, seg = lit.backend.render(lit.viewer)
        key = seg.astype(np.int64) * 10_000 + np.round(depth * 1000).astype(np.int64)  # mm

        def mixed(img):  # (label, depth) cells whose pixels have more than one colour
            cells: dict[int, set] = {}
            for k, c in zip(key.ravel(), map(tuple, img.reshape(-1, 3)), strict=True):
                cells.setdefault(k, set()).add(c)
            return sum(len(v) > 1 for v in cells.values())

        assert a.shape == b.shape and mixed(b) > 20 and mixed(b) > 5 * mixed(a), (
            mixed(a),
            mixed(b),
        )
    finally:
        flat.close()
        lit.close()
    env = gymnasium.make("sgmp/DoubleBin-v0", backend=backend, render_mode="rgb_array_list", **kw)
    env = RecordVideo(env, str(tmp_path / "v"), episode_trigger=lambda i: True, disable_logger=True)
    oracle = registry.resolve("policy", "scripted")(seed=1)
    try:
        obs, _ = env.reset(seed=1)
        oracle.reset(1)
        steps, done, hand_seen = 0, False, False
        while not done:
            obs, _, term, trunc, info = env.step(oracle.act(obs, env.unwrapped))
            frames = env.recorded_frames
            blue = [((f[..., 2] > 150) & (f[..., 0] < 110)).sum() for f in frames]
            hand_seen |= max(blue) > 30
            steps, done = steps + 1, term or trunc
        n_frames = len(env.recorded_frames)
        assert info["success"] and hand_seen
    finally:
        env.close()
    assert n_frames >= 5 * steps + 1, (n_frames, steps)
    (video,) = (tmp_path / "v").glob("*.mp4")
    assert abs(iio.imread(video).shape[0] - n_frames) <= 1  # the encoder may drop the last
