"""Primitives and grasped state on every backend, with fixed seeds."""

import math

import numpy as np
import pytest

from sgmp_bench.experiments.parity import grasp_success, place_flat_cube, top_grasp
from sgmp_bench.grasp import is_grasped
from sgmp_bench.primitives import PRIMITIVE_NAMES, valid_primitives, yaw_from_params
from sgmp_bench.tasks.base import settle

GRASP, POKE, OPEN = (PRIMITIVE_NAMES.index(n) for n in ("grasp", "poke", "open_gripper"))


def test_validity_masks():
    assert valid_primitives(False).tolist() == [True, True, False, False, False]
    assert valid_primitives(True).tolist() == [False, False, True, True, True]
    assert yaw_from_params(1.0, 0.0) == pytest.approx(math.pi / 2)


def test_top_grasp_success_rate(sim, scene):
    backend, _ = sim
    rate = grasp_success(backend, scene, tries=40)
    assert rate >= 0.95, f"top grasp succeeded in {rate:.0%} of 40 tries"


def test_air_grasp_is_not_grasped(sim, scene):
    backend, ex = sim
    backend.set_object_pose("object", np.array([0.1, -0.13, 0.036]), np.array([1.0, 0, 0, 0]))
    settle(backend, "object")
    res = top_grasp(ex, scene, np.array([-0.1, 0.15, 0.036]), 0.0)
    assert not res.grasped and not is_grasped(backend, scene.objects[0])
    assert "grasp missed" in res.notes


def test_open_releases(sim, scene):
    backend, ex = sim
    pos, yaw = place_flat_cube(backend, scene, np.random.default_rng(3))
    assert top_grasp(ex, scene, pos, yaw).grasped
    res = ex.execute(OPEN, np.zeros(5), scene.objects[0])
    assert not res.grasped
    settle(backend, "object")
    z = backend.get_object_pose("object")[0][2]
    assert z == pytest.approx(pos[2], abs=0.005), "the cube falls back to the floor"
    hand, _ = backend.hand_state()
    assert np.allclose(hand[:3], scene.hand.home[:3], atol=0.01), "the hand returned home"


def test_the_fingers_close_along_a_ramp_not_at_their_force_limit(sim, scene):
    """`set_fingers` moves the fingers' target over `finger_ramp` of gripper_time: the fingers
    close at about finger_range / (0.75 * 0.24 s) = 0.22 m/s on every engine and are shut when
    it ends. A step target drove them at their force limit (0.7-0.9 m/s in the first 10 ms)
    into what they met; on MuJoCo a finger went 13 mm into a bowl's 6 mm wall and jammed
    there."""
    backend, ex = sim
    widths = []
    run = ex._run

    def sampled(n):
        run(n)
        widths.append(backend.hand_state()[1])

    ex._run = sampled
    ex.set_fingers(0.0)
    period = backend.timestep * ex._control_steps
    speed = np.abs(np.diff(np.r_[scene.hand.finger_range, widths[:-1]])) / period
    assert speed.max() < 0.35, f"fingers closed at up to {speed.max():.2f} m/s"
    assert widths[-1] < 0.003, f"still {widths[-1] * 1000:.1f} mm open"


def test_an_object_that_comes_home_on_the_open_hand_is_grasped(sim, scene):
    """The grasped state a primitive reports is the one after it has ended: an object that
    hangs on the open hand after a missed grasp (a bowl on the finger that was inside it) and
    rides home with it is grasped by the height rule, and the next primitive may move it; it
    was reported 'not grasped', so every later step of the episode was an invalid grasp of an
    object out of view."""
    backend, ex = sim
    obj = scene.objects[0]
    backend.set_object_pose("object", np.array([0.1, -0.13, 0.036]), np.array([1.0, 0, 0, 0]))
    settle(backend, "object")
    closed = []

    def hang_on_the_hand():
        tcp, width = backend.hand_state()
        if width < 0.01:
            closed.append(True)
        elif closed:  # open again after the miss: the object hangs under the hand
            backend.set_object_pose("object", np.asarray(tcp[:3]) - [0, 0, 0.06], [1.0, 0, 0, 0])

    ex.frame_hook = hang_on_the_hand
    res = top_grasp(ex, scene, np.array([-0.1, 0.15, 0.036]), 0.0)  # in the air: misses
    assert "grasp missed" in res.notes and closed
    hand, _ = backend.hand_state()
    assert np.allclose(hand[:3], scene.hand.home[:3], atol=0.01), "the hand returned home"
    assert backend.get_object_pose("object")[0][2] > 2 * obj.max_dimension
    assert res.grasped and is_grasped(backend, obj)
    assert "object carried home on the open hand" in res.notes


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, -1.0), (-0.7071, 0.7071)])
def test_poke_moves_the_object_in_the_commanded_direction(sim, scene, direction):
    backend, ex = sim
    d = np.r_[direction, 0.0]
    start = np.array([0.0, -0.135, 0.036])
    backend.set_object_pose("object", start, np.array([1.0, 0, 0, 0]))
    settle(backend, "object")
    pos, _ = backend.get_object_pose("object")
    half = scene.objects[0].max_dimension / 2
    loc = pos - half * d  # centre of the face opposite the push
    params = np.r_[0.6 * d[:2], 0.0, direction[1], -direction[0]]
    res = ex.execute(POKE, params, scene.objects[0], loc, -d)
    assert not res.grasped
    settle(backend, "object")
    moved = backend.get_object_pose("object")[0] - pos
    assert np.linalg.norm(moved[:2]) > 0.01
    assert moved[:2] @ d[:2] / np.linalg.norm(moved[:2]) > 0.9


def test_a_lost_grasp_opens_the_fingers_before_the_hand_goes_home(sim, scene):
    """When a carrying primitive ends with nothing between the pads, the hand opens where it
    is and then returns home: whatever is still caught on a finger (a mug's rim) is left there,
    not carried out of every camera's view."""
    backend, ex = sim
    pos, yaw = place_flat_cube(backend, scene, np.random.default_rng(5))
    assert top_grasp(ex, scene, pos, yaw).grasped
    # the grasp is lost mid-carry: the cube leaves the hand
    backend.set_object_pose("object", np.array([0.1, -0.13, 0.036]), np.array([1.0, 0, 0, 0]))
    res = ex.execute(
        PRIMITIVE_NAMES.index("move_delta"), np.r_[0.5, 0, 0, 0, 1.0], scene.objects[0]
    )
    assert not res.grasped
    hand, width = backend.hand_state()
    assert width == pytest.approx(scene.hand.finger_range, abs=0.002), "the fingers opened"
    assert np.allclose(hand[:3], scene.hand.home[:3], atol=0.01), "the hand returned home"
