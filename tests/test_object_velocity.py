"""`Backend.get_object_velocity` on every engine: the velocity of the object frame's origin
and the angular velocity, in the world frame, agree with the finite differences of
`get_object_pose` while an object tumbles (the engines report the centre of mass's velocity;
the mug's centre of mass lies off its frame's origin, so a missing conversion shows)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sgmp_bench.objects import get_object
from sgmp_bench.spec import SceneSpec, quat_to_matrix
from tests.conftest import BACKENDS, make_backend


def _rot(q):
    return Rotation.from_matrix(quat_to_matrix(q))


@pytest.mark.parametrize("backend_name", BACKENDS)
@pytest.mark.parametrize("obj_name", ["cube5", "mug_00"])
def test_object_velocity_matches_the_pose_differences(backend_name, obj_name):
    obj = get_object(obj_name)
    b = make_backend(backend_name, SceneSpec(objects=(obj,)))
    try:
        b.teleport_hand(np.array([0.3, 0.25, 0.4, 0.0]), 0.08)  # out of the way
        tilt = Rotation.from_euler("xyz", [0.6, 0.4, 0.3]).as_quat()  # x, y, z, w
        b.set_object_pose(obj.name, np.array([0.0, 0.0, 0.12]), np.r_[tilt[3], tilt[:3]])
        v0, w0 = b.get_object_velocity(obj.name)
        assert np.allclose(v0, 0.0, atol=1e-6) and np.allclose(w0, 0.0, atol=1e-6)
        dt = b.timestep
        lin_err, ang_err, speeds, spins = [], [], [], []
        pose = b.get_object_pose(obj.name)
        for _ in range(int(0.4 / dt)):
            b.step(1)
            nxt, nvel = b.get_object_pose(obj.name), b.get_object_velocity(obj.name)
            v_fd = (nxt[0] - pose[0]) / dt
            w_fd = (_rot(nxt[1]) * _rot(pose[1]).inv()).as_rotvec() / dt
            # the engines integrate semi-implicitly: the new velocity moved the body this step
            lin_err.append(np.linalg.norm(v_fd - nvel[0]))
            ang_err.append(np.linalg.norm(w_fd - nvel[1]))
            speeds.append(np.linalg.norm(nvel[0]))
            spins.append(np.linalg.norm(nvel[1]))
            pose = nxt
        assert max(speeds) > 0.5 and max(spins) > 2.0, "the drop must move and turn the object"
        # medians over the tumble (contacts make single steps deviate)
        assert np.median(lin_err) < 0.02, f"linear velocity off by {np.median(lin_err):.3f} m/s"
        assert np.median(ang_err) < 0.1, f"angular velocity off by {np.median(ang_err):.3f} rad/s"
        b.step(int(1.5 / dt))  # at rest after it settles
        v, w = b.get_object_velocity(obj.name)
        assert np.linalg.norm(v) < 0.05 and np.linalg.norm(w) < 0.5
    finally:
        b.close()
