"""Servo-tracking parity: one control law on every engine.

The same moves (drawn at random, seeded) on MuJoCo, PyBullet and SAPIEN: the hand's path,
sampled at every servo-target update, agrees across engines, and every move ends on its target
and at rest. Measured before the shared law: PyBullet's unitless position motors followed a
different path (11.7 mm, 16 deg from MuJoCo's mid-move), and after a 1.5 rad turn MuJoCo and
SAPIEN were still 10 deg short and turning at 2 rad/s when the fixed settle ended."""

import numpy as np
import pytest

from sgmp_bench.primitives import PrimitiveExecutor
from sgmp_bench.spec import SceneSpec, default_rig
from tests.conftest import BACKENDS, make_backend


def _moves(seed: int, n: int = 4) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-0.25, -0.25, 0.08]), np.array([0.25, 0.25, 0.5])
    return [np.r_[rng.uniform(lo, hi), rng.uniform(-1.6, 1.6)] for _ in range(n)]


def _run(name: str, moves: list[np.ndarray]):
    """The hand's (x, y, z, yaw, width) at every servo update, and after each move its error
    from the target and its speed over the next physics step."""
    scene = SceneSpec(cameras=default_rig())
    b = make_backend(name, scene)
    try:
        ex = PrimitiveExecutor(b, scene)
        ex.reset()
        path: list[np.ndarray] = []
        ex.frame_hook = lambda: path.append(np.r_[b.hand_state()[0], b.hand_state()[1]])
        ends = []
        for goal in moves:
            ex.move(goal, width=0.0 if len(ends) % 2 else scene.hand.finger_range)
            q0 = np.asarray(b.hand_state()[0])
            b.step(1)
            q1 = np.asarray(b.hand_state()[0])
            ends.append((q0 - goal, (q1 - q0) / b.timestep))
        return np.array(path), ends
    finally:
        b.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_the_hand_follows_the_same_path_on_every_engine(seed):
    moves = _moves(seed)
    runs = {name: _run(name, moves) for name in BACKENDS}
    ref, _ = runs["mujoco"]
    for name, (path, ends) in runs.items():
        assert path.shape == ref.shape, name
        d = np.abs(path - ref)
        assert d[:, :3].max() < 0.004, f"{name}: {d[:, :3].max() * 1000:.1f} mm from MuJoCo's path"
        assert np.degrees(d[:, 3].max()) < 1.5, f"{name}: {np.degrees(d[:, 3].max()):.2f} deg"
        assert d[:, 4].max() < 0.001, f"{name}: finger width {d[:, 4].max() * 1000:.2f} mm off"
        for err, speed in ends:  # on target and still when each move ends
            assert np.abs(err[:3]).max() < 5e-4 and abs(np.degrees(err[3])) < 1.0, (name, err)
            assert np.linalg.norm(speed[:3]) < 0.01 and abs(speed[3]) < 0.15, (name, speed)


def test_mujoco_hand_targets_reach_their_named_actuators():
    """MuJoCo's set_hand_target writes the pose and width as one slice of `ctrl` (the model's
    hand and finger actuators are in order): each value lands on the actuator of its joint."""
    scene = SceneSpec(cameras=default_rig())
    b = make_backend("mujoco", scene)
    try:
        assert isinstance(b._hand_ctrl, slice)  # the fast path is the one taken
        b.data.ctrl[:] = -9.0
        b.set_hand_target(np.array([0.11, -0.07, 0.31, 0.9]), 0.023)
        named = {"hand_x": 0.11, "hand_y": -0.07, "hand_z": 0.31, "hand_yaw": 0.9}
        named.update(left_finger=0.023, right_finger=0.023)
        for joint, value in named.items():
            assert b.data.ctrl[b.model.actuator(joint).id] == value, joint
        assert (b.data.ctrl == -9.0).sum() == b.model.nu - 6  # nothing else written
    finally:
        b.close()
