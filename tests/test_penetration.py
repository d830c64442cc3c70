"""An object left inside the static world is a simulation fault with its reason, never a silent
invalid episode (PyBullet once let meshes sink 31-47 mm into the table unnoticed); and the
hand's approaches do not press objects into it in the first place."""

import numpy as np
import pytest

from sgmp_bench import penetration
from sgmp_bench.backend import SimulationError
from sgmp_bench.env import SgmpEnv
from sgmp_bench.objects import SPLITS, get_object, split_objects
from sgmp_bench.primitives import PRIMITIVE_NAMES, PrimitiveExecutor
from sgmp_bench.spec import SceneSpec, yaw_quat
from sgmp_bench.tasks.base import object_pose, settle
from tests.conftest import BACKENDS, make_backend

CUBE = get_object("cube5")
UP = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "pos, quat, depth, where",
    [
        ((0.3, 0.0, 0.025), UP, 0.0, None),  # resting on the table
        ((0.3, 0.0, 0.015), UP, 0.01, "table"),  # 1 cm into it
        ((0.3, 0.0, 0.025 - 0.002), yaw_quat(0.7), 0.002, "table"),
        ((0.0, -0.135, 0.035 - 0.007), UP, 0.007, "bin0_floor"),
        ((0.0, -0.135, 0.035 - 0.018), UP, 0.018, "bin0_floor"),  # through the 1 cm floor
        ((0.0, 0.26 + 0.005 + 0.025 - 0.005, 0.04), UP, 0.005, "bin1_wall_y1"),  # into a wall
        # a corner resting 1 mm into a wall's top, 5 mm past its inner face: the centre lies
        # beyond both faces, and the shallower is the depth (sideways it read 5 mm)
        (
            (0.0, 0.255 + 0.005 - 0.025 * 2**0.5, 0.06 + 0.025 - 0.001),
            yaw_quat(0.7854),
            0.001,
            "bin1_wall_y1",
        ),
    ],
)
def test_penetration_depth_of_the_hull_into_static_boxes(pos, quat, depth, where):
    d, name = penetration.penetration(
        CUBE, np.asarray(pos), np.asarray(quat), SceneSpec().static_boxes()
    )
    assert d == pytest.approx(depth, abs=1e-9) and name == where


def _fake_lift() -> SgmpEnv:
    """LiftCube on the kinematic test engine, small: poses are set by hand there."""
    return SgmpEnv(
        task="LiftCube-v0",
        backend="fake",
        camera_size=48,
        n_object_points=32,
        n_background_points=96,
    )


@pytest.mark.parametrize(
    "z, message",
    [
        (0.01, "is 10.0 mm inside 'table'"),
        (-0.3, "fell through the table"),
        (-12.5, "fell through the table"),  # past the world's limit, below the table
    ],  # a 4 cm cube
)
def test_a_sunken_object_ends_the_episode_as_a_simulation_fault(z, message):
    env = _fake_lift()
    try:
        obs, _ = env.reset(seed=0)
        pos, quat = env.backend.get_object_pose("object")
        env.backend.set_object_pose("object", np.r_[pos[:2], z], quat)  # the engine lets it sink
        i = int(np.flatnonzero(obs["mask"])[0])
        _, r, term, trunc, info = env.step({"primitive": 1, "point": i, "params": np.zeros(5)})
        assert term and not info["success"] and r == -1.0
        assert message in info["sim_error"]
        # within the limit (resting contact) nothing is flagged
        env.reset(seed=0)
        pos, quat = env.backend.get_object_pose("object")
        env.backend.set_object_pose("object", pos - [0.0, 0.0, 0.004], quat)
        _, _, term, _, info = env.step({"primitive": 1, "point": i, "params": np.zeros(5)})
        assert info["sim_error"] is None
    finally:
        env.close()


ALL = [n for s in SPLITS for n in split_objects(s)]
GRASP, POKE = PRIMITIVE_NAMES.index("grasp"), PRIMITIVE_NAMES.index("poke")


@pytest.mark.parametrize("backend_name", BACKENDS)
def test_guarded_approaches_press_no_object_into_the_floor(backend_name):
    """Every object of the set, resting upright on a bin floor: a top grasp centred on its
    highest point (the fingers land on it) and a poke straight down into it (commanded 10 cm
    deep) leave it at most 5 mm inside the floor at every servo update. Measured before the
    guarded approaches and MuJoCo's stiffer contacts: up to 14 mm on MuJoCo (capsules pressed
    by a poke), 47 mm on PyBullet (a bottle); now at most 4.4 mm (MuJoCo, ring_03)."""
    worst = {}
    for name in ALL:
        obj = get_object(name)
        scene = SceneSpec(objects=(obj,), cameras=())
        b = make_backend(backend_name, scene)
        try:
            ex = PrimitiveExecutor(b, scene)
            boxes, local = scene.static_boxes(), obj.local_vertices()
            bin0 = scene.bins[0]
            reach = float(np.linalg.norm(local, axis=1).max())
            for k, params in ((GRASP, [0.0, 1.0, 0, 0, 0]), (POKE, [0, 0, -1.0, 0, 1.0])):
                ex.reset()
                start = np.r_[bin0.center_xy, bin0.floor_z + reach + 0.01]
                b.set_object_pose(obj.name, start, np.array([1.0, 0, 0, 0]))
                settle(b, obj.name)
                pose = object_pose(b, obj.name)
                top = np.r_[pose.pos[:2], pose.apply(local)[:, 2].max()]
                depth = [0.0]

                def record(depth=depth, obj=obj, b=b, boxes=boxes):
                    pos, quat = b.get_object_pose(obj.name)
                    depth.append(penetration.penetration(obj, pos, quat, boxes)[0])

                ex.frame_hook = record
                ex.execute(k, np.array(params), obj, top, np.array([0.0, 0.0, 1.0]))
                worst[(name, PRIMITIVE_NAMES[k])] = max(depth)
        finally:
            b.close()
    deep = {key: round(d * 1000, 1) for key, d in worst.items() if d > 0.005}
    assert not deep, f"{backend_name}: pressed into the floor (mm): {deep}"


def test_settling_lifts_an_object_an_engine_left_inside_a_floor():
    """`settle` ends with the object out of the static world: one an engine keeps 9 mm inside
    the table (an engine that holds whatever pose it is given) is lifted by its depth + 1 mm
    and settled again; one in resting contact (2 mm) is left where it is."""

    class Holding:  # keeps the object wherever it is put
        timestep = 0.004

        def __init__(self, scene):
            self.scene, self.pose = scene, None

        def step(self, n=1):
            pass

        def set_object_pose(self, name, pos, quat):
            self.pose = (np.asarray(pos, float), np.asarray(quat, float))

        def get_object_pose(self, name):
            return self.pose

    b = Holding(SceneSpec(objects=(CUBE,)))
    b.set_object_pose(CUBE.name, np.array([0.3, 0.0, 0.025 - 0.009]), UP)
    settle(b, CUBE.name)
    assert object_pose(b, CUBE.name).pos[2] == pytest.approx(0.026, abs=1e-9)
    b.set_object_pose(CUBE.name, np.array([0.3, 0.0, 0.025 - 0.002]), UP)
    settle(b, CUBE.name)
    assert object_pose(b, CUBE.name).pos[2] == pytest.approx(0.023, abs=1e-9)


def test_the_wedge_mujoco_kept_inside_a_bin_floor_now_resets():
    """DoubleBin's train split, seed 80, on MuJoCo: the drop left wedge_01 9.2 mm inside
    bin1_floor (PyBullet and SAPIEN rest it on top)."""
    env = SgmpEnv(
        backend="mujoco",
        task_options={"object": "train"},
        camera_size=48,
        n_object_points=16,
        n_background_points=32,
    )
    try:
        _, info = env.reset(seed=80)
        assert info["object"].startswith("wedge")
        pose = object_pose(env.backend, "object")
        d, _ = penetration.penetration(env.object, pose.pos, pose.quat, env.scene.static_boxes())
        assert d <= penetration.LIMIT
    finally:
        env.close()


def test_an_object_pushed_off_the_table_is_a_failed_episode_not_a_fault():
    # MuJoCo DoubleBin seed 19 under the random policy: a poke sent the cube over the table's
    # edge (y > 0.5 m), which was reported as "fell through the table"
    from sgmp_bench.experiments.evaluation import run_episode

    env = _fake_lift()
    try:
        obs, _ = env.reset(seed=0)
        _, quat = env.backend.get_object_pose("object")
        half_y = env.scene.table_size[1] / 2
        env.backend.set_object_pose("object", np.array([0.0, half_y + 0.1, -0.3]), quat)
        assert penetration.off_table(env.backend, env.scene) == ["object"]
        penetration.check(env.backend, env.scene)  # not a fault
        i = int(np.flatnonzero(obs["mask"])[0])
        _, r, term, trunc, info = env.step({"primitive": 4, "point": i, "params": np.zeros(5)})
        assert term and not trunc and not info["success"]
        assert info["sim_error"] is None and info["off_table"] == ["object"]
        # fallen past the world's limit (2 m) during the primitive: still off the table
        env.reset(seed=0)
        env.backend.set_object_pose("object", np.array([0.0, half_y + 0.1, -12.5]), quat)
        _, _, term, _, info = env.step({"primitive": 4, "point": i, "params": np.zeros(5)})
        assert term and info["sim_error"] is None and info["off_table"] == ["object"]
        # inside the footprint the same depth is still the engine's fault
        env.reset(seed=0)
        env.backend.set_object_pose("object", np.array([0.0, half_y - 0.1, -0.3]), quat)
        assert penetration.off_table(env.backend, env.scene) == []
        with pytest.raises(SimulationError, match="fell through the table"):
            penetration.check(env.backend, env.scene)
    finally:
        env.close()

    class PushOff:  # a policy whose first action is followed by the object leaving the table
        name = "push_off"

        def reset(self, seed):
            pass

        def act(self, obs, env):
            pos, q = env.backend.get_object_pose("object")
            env.backend.set_object_pose("object", np.array([0.0, half_y + 0.1, -0.3]), q)
            return {"primitive": 4, "point": 0, "params": np.zeros(5)}

    env = _fake_lift()
    try:
        rec = run_episode(env, PushOff(), seed=0)
    finally:
        env.close()
    assert rec["error"] is None and rec["off_table"] == ["object"] and not rec["success"]
    assert rec["steps"] == 1


@pytest.mark.parametrize("backend_name", BACKENDS)
def test_a_held_object_is_not_pressed_into_the_bins(backend_name):
    """A cube held by a top grasp and moved by move_to to random points on a bin floor
    (commanded 5 cm below it) and low on a bin's side, towards a wall: the held move stops
    where the cube is blocked, and the cube is at most 3 mm inside the static world at every
    servo update and at the end (the faults are at 5 mm). Unguarded, the servo pressed it on
    until the settle ended: PyBullet left it 5.0 and 6.2 mm inside a wall in these 16 moves,
    and the default suite's main job had 6 such faults in 360 episodes (up to 9.7 mm)."""
    from sgmp_bench.experiments.parity import place_flat_cube, top_grasp

    move_to = PRIMITIVE_NAMES.index("move_to")
    scene = SceneSpec(cameras=())
    obj, boxes = scene.objects[0], scene.static_boxes()
    b = make_backend(backend_name, scene)
    rng = np.random.default_rng(0)
    worst, blocked = [], 0
    try:
        ex = PrimitiveExecutor(b, scene)
        for t in range(16):
            ex.reset()
            pos, yaw = place_flat_cube(b, scene, rng)
            assert top_grasp(ex, scene, pos, yaw).grasped, t
            depth = [0.0]

            def record(depth=depth):
                p, q = b.get_object_pose(obj.name)
                depth.append(penetration.penetration(obj, p, q, boxes)[0])

            ex.frame_hook = record
            bn = scene.bins[rng.integers(len(scene.bins))]
            lo, hi = bn.inner_bounds(0.0)
            if t % 2 == 0:  # onto the floor
                loc = np.r_[rng.uniform(lo, hi), bn.floor_z]
                params = np.r_[rng.uniform(-0.3, 0.3, 2), -1.0, rng.uniform(-1, 1, 2)]
            else:  # low, towards a wall
                loc = np.r_[rng.uniform(lo, hi), bn.floor_z + 0.03]
                d = np.zeros(2)
                d[rng.integers(2)] = rng.choice([-1, 1])
                params = np.r_[d, rng.uniform(-0.6, 0.0), rng.uniform(-1, 1, 2)]
            res = ex.execute(move_to, params, obj, loc, np.array([0.0, 0.0, 1.0]))
            ex.frame_hook = None
            record()
            worst.append(round(max(depth) * 1000, 1))
            blocked += "held object blocked" in res.notes
    finally:
        b.close()
    assert max(worst) <= 3.0, f"{backend_name}: held cube pressed in (mm per move): {worst}"
    assert blocked >= 4, f"only {blocked} of 16 held moves were stopped by the guard"


@pytest.mark.parametrize("backend_name", BACKENDS)
def test_a_held_move_through_free_space_is_not_stopped(backend_name):
    """The held-move guard stops only where the held object meets the world: a cube held by a
    top grasp and moved by move_delta up, sideways and back above the bins reaches each commanded
    pose (within 1 cm, as an unguarded move does) with no "held object blocked" note."""
    from sgmp_bench.experiments.parity import place_flat_cube, top_grasp

    move_delta = PRIMITIVE_NAMES.index("move_delta")
    scene = SceneSpec(cameras=())
    obj = scene.objects[0]
    b = make_backend(backend_name, scene)
    rng = np.random.default_rng(1)
    try:
        ex = PrimitiveExecutor(b, scene)
        for _ in range(2):
            ex.reset()
            pos, yaw = place_flat_cube(b, scene, rng)
            assert top_grasp(ex, scene, pos, yaw).grasped
            for d in ([0, 0, 0.5], [0.6, 0.3, 0.0], [-0.6, -0.3, -0.2]):
                goal = ex.commanded_pose[:3] + ex.cfg.move_delta_scale * np.asarray(d)
                res = ex.execute(move_delta, np.r_[d, 0.0, 1.0], obj)
                tcp, _ = b.hand_state()
                assert res.grasped and "held object blocked" not in res.notes, res.notes
                np.testing.assert_allclose(ex.commanded_pose[:3], goal, atol=1e-9)
                assert np.linalg.norm(np.asarray(tcp[:3]) - goal) < 0.01
    finally:
        b.close()
