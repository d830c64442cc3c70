"""Parity: the three backends give the same answers within tolerances, and each engine's own
conventions (quaternion order, camera axes, depth encoding, joint order, timestep, gravity) are
converted at the seam."""

import math

import numpy as np
import pytest

from sgmp_bench.camera import fuse_rig
from sgmp_bench.experiments import parity
from sgmp_bench.spec import SEG_HAND, CameraSpec, SceneSpec, default_rig, quat_mul, yaw_quat
from tests.conftest import BACKENDS, make_backend


@pytest.fixture(scope="module")
def rig_rows():
    rows = {}
    for name in BACKENDS:
        scene = SceneSpec(cameras=default_rig())
        b = make_backend(name, scene)
        try:
            rows[name] = parity.rig_errors(b, scene)
        finally:
            b.close()
    return rows


@pytest.mark.parametrize("name", BACKENDS)
def test_rig_cloud_matches_the_analytic_scene(rig_rows, name):
    e_obj, e_bg, per_cam = rig_rows[name]
    assert e_obj < 0.003 and e_bg < 0.003
    assert all(n > 20 for n in per_cam), "every camera sees the cube"


def test_object_points_per_camera_agree_across_backends(rig_rows):
    ref = np.asarray(rig_rows["mujoco"][2], float)
    for name in BACKENDS:
        got = np.asarray(rig_rows[name][2], float)
        assert np.all(np.abs(got - ref) <= 0.10 * ref), f"{name}: {got} vs mujoco {ref}"


@pytest.mark.parametrize("name", BACKENDS)
def test_marker_lands_on_its_projected_pixel(name):
    assert parity.marker_error(name) < 1.0


def test_the_same_poke_moves_the_cube_the_same_way():
    disps = []
    for name in BACKENDS:
        scene = SceneSpec(cameras=())
        b = make_backend(name, scene)
        try:
            disps.append(parity.reference_poke(b, scene))
        finally:
            b.close()
    for d in disps:
        assert np.linalg.norm(d) > 0.02
    rows = [
        parity.ParityRow(n, 0, 0, [], 0, 0, 0, list(d), 0)
        for n, d in zip(BACKENDS, disps, strict=True)
    ]
    agree = parity.poke_agreement(rows)
    assert agree["min_cosine"] > 0.8, agree
    assert agree["max_magnitude_ratio"] < 2.0, agree


@pytest.mark.parametrize("name", BACKENDS)
def test_a_cube_grasped_off_its_faces_stays_in_the_hand_through_a_turning_lift(name):
    """The cells where MuJoCo's pads, with torsional friction 0.01, let the cube twist out
    (grasps 30 and 35 deg off the faces and 1 cm off centre, then a lift with a sideways move and
    a 0.8 rad turn: 4 of 8 held, against 8 of 8 on PyBullet and SAPIEN; 55-56 of 56 over all
    cells on every engine at HandSpec.pad_torsion = 0.02). Learned LiftCube policies grasp so."""
    rows = parity.grasp_hold(name, yaws=(30, 35), offsets=(0.01,), turn=True)
    held = sum(h for *_, h in rows)
    assert held >= 7, f"{name} kept the cube in {held} of 8 turning lifts: {rows}"


@pytest.fixture(params=BACKENDS)
def bare(request):
    top = CameraSpec(
        "top",
        (0.0, 0.0, 1.4),
        (0.0, 0.0, 0.0),
        up=(1.0, 0.0, 0.0),
        width=160,
        height=160,
        fovy_deg=40.0,
    )
    scene = SceneSpec(cameras=(top,))
    b = make_backend(request.param, scene)
    yield b, scene
    b.close()


def test_quaternions_round_trip_in_wxyz(bare):
    b, _ = bare
    q = np.array(quat_mul(yaw_quat(0.7), (math.cos(0.3), math.sin(0.3), 0.0, 0.0)))
    b.set_object_pose("object", np.array([0.1, 0.1, 0.3]), q)
    pos, got = b.get_object_pose("object")
    assert np.allclose(pos, [0.1, 0.1, 0.3], atol=1e-6)
    assert abs(abs(float(got @ q)) - 1.0) < 1e-6


def test_timestep_and_gravity_in_si_units(bare):
    b, scene = bare
    assert b.timestep == pytest.approx(scene.physics.timestep)
    b.set_object_pose("object", np.array([0.3, 0.3, 0.4]), np.array([1.0, 0, 0, 0]))
    t = 0.2
    b.step(round(t / b.timestep))
    z = b.get_object_pose("object")[0][2]
    assert z == pytest.approx(0.4 - 0.5 * 9.81 * t * t, abs=0.01)


def test_hand_joint_order_and_frame(bare):
    b, scene = bare
    pose = np.array([0.08, -0.05, 0.3, 0.6])
    b.teleport_hand(pose, 0.03)
    got, width = b.hand_state()
    assert np.allclose(got, pose, atol=1e-6) and width == pytest.approx(0.03, abs=1e-6)
    cam = scene.cameras[0]
    pts, labels, _ = fuse_rig([(cam, *b.render(cam))])
    hand = pts[labels == SEG_HAND]
    assert len(hand) > 100
    xy = hand[:, :2] - hand[:, :2].mean(axis=0)
    assert np.allclose(hand[:, :2].mean(axis=0), pose[:2], atol=0.005)
    # the palm is long along the hand's y axis, which is (-sin yaw, cos yaw) in the world
    major = np.linalg.eigh(xy.T @ xy)[1][:, -1]
    assert abs(major @ [-math.sin(pose[3]), math.cos(pose[3])]) > 0.99
    # the palm's top face is seen at its true height (depth encoding)
    top = scene.hand.palm_box().pos[2] + scene.hand.palm_size[2] / 2
    assert np.median(hand[:, 2]) == pytest.approx(pose[2] + top, abs=0.003)
