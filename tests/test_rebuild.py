"""Swapping scenes in place (SAPIEN's `rebuild`) gives the same world as a fresh backend."""

import dataclasses

import numpy as np

from sgmp_bench.spec import BoxSpec, ObjectSpec, SceneSpec, default_rig
from sgmp_bench.tasks.base import settle
from sgmp_bench.tasks.door import DoorTask
from tests.conftest import make_backend


def _drop_and_look(b, scene):
    b.set_object_pose("object", np.array([0.02, -0.13, 0.06]), np.array([0.96, 0.0, 0.28, 0.0]))
    settle(b, "object")
    pos, quat = b.get_object_pose("object")
    _, labels = b.render(scene.cameras[0])
    return pos, quat, labels


def test_sapien_rebuild_matches_a_fresh_backend():
    base = SceneSpec(cameras=default_rig(64, 64))
    other = dataclasses.replace(
        base, objects=(ObjectSpec("object", (BoxSpec("object_box", (0.07, 0.03, 0.05)),)),)
    )
    b = make_backend("sapien", base)
    try:
        b.rebuild(DoorTask().sample(None, base.cameras).scene)  # an articulation and no bins
        assert b.joint_position("door") == 0.0
        b.rebuild(other)
        pos, quat, labels = _drop_and_look(b, other)
    finally:
        b.close()
    fresh = make_backend("sapien", other)
    try:
        pos_f, quat_f, labels_f = _drop_and_look(fresh, other)
    finally:
        fresh.close()
    assert np.allclose(pos, pos_f, atol=1e-4) and np.allclose(quat, quat_f, atol=1e-3)
    assert np.array_equal(labels, labels_f)  # no leftovers of the door scene in the picture
