"""Domain randomisation: off by default, reproducible per seed, recorded, and effective."""

import json

import numpy as np
import pytest

from sgmp_bench.camera import depth_to_world
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.suite import SuiteError, load_suite
from sgmp_bench.randomization import RandomizeOptions, Randomizer
from sgmp_bench.spec import SEG_OBJECT, SEG_TABLE, SceneSpec, default_rig
from tests.conftest import BACKENDS

SMALL = dict(camera_size=64, n_object_points=32, n_background_points=64)
SCENE_DR = RandomizeOptions(
    object_friction=(0.5, 1.2),
    table_friction=(0.4, 1.0),
    finger_friction=(1.0, 2.0),
    object_mass=(0.5, 2.0),
    gripper_gains=(0.7, 1.3),
    timestep=(0.003, 0.005),
    camera_position=0.01,
    camera_rotation=1.0,
)


def test_off_by_default_and_rejects_bad_ranges(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: x\n")
    assert not load_suite(p).randomize.enabled
    p.write_text("name: x\nrandomize:\n  timestep: [0.001, 0.02]\n")
    with pytest.raises(SuiteError, match=r":3: 'randomize.timestep' must lie within"):
        load_suite(p)
    p.write_text("name: x\nrandomize: {object_mass: [2.0, 1.0]}\n")
    with pytest.raises(SuiteError, match=r"'randomize.object_mass' must be \[lo, hi\]"):
        load_suite(p)
    p.write_text("name: x\ntask: Door-v0\nrandomize: {object_scale: [0.9, 1.1]}\n")
    with pytest.raises(SuiteError, match="Door-v0 does not support object_scale"):
        load_suite(p)


@pytest.mark.parametrize("backend", BACKENDS)
def test_scene_draw_is_applied_recorded_and_reproducible(backend):
    env = SgmpEnv(backend=backend, randomize=SCENE_DR, **SMALL)
    try:
        _, info = env.reset(seed=3)
        draw = info["randomization"]
        assert set(draw) == {
            "object_friction",
            "table_friction",
            "finger_friction",
            "object_mass",
            "gripper_gains",
            "timestep",
            "cameras",
        }
        json.dumps(draw)  # it goes into episodes.jsonl
        assert env.backend.timestep == pytest.approx(draw["timestep"])
        assert env.scene.objects[0].friction == draw["object_friction"]
        assert env.scene.objects[0].mass == pytest.approx(0.1 * draw["object_mass"])
        assert env.scene.physics.table_friction == draw["table_friction"]
        assert env.scene.hand.kp_xyz == pytest.approx(4000.0 * draw["gripper_gains"])
        # the primitives still work under the draw: a step runs and reports
        obs, r, *_, step_info = env.step({"primitive": 1, "point": 0, "params": np.zeros(5)})
        assert np.isfinite(r) and step_info["sim_error"] is None
        _, info2 = env.reset(seed=3)
        assert info2["randomization"] == draw
        _, info3 = env.reset(seed=4)
        assert info3["randomization"] != draw
    finally:
        env.close()


def test_camera_jitter_is_a_calibration_error():
    """Rendering from a moved camera but back-projecting with the nominal one tilts the table."""
    cams = default_rig(64, 64)
    r = Randomizer(RandomizeOptions(camera_rotation=2.0))
    s = r.sample(np.random.default_rng(0), cams)
    moved = r.apply(SceneSpec(cameras=cams), s).cameras
    from tests.conftest import make_backend

    b = make_backend("mujoco", SceneSpec(cameras=moved))
    try:
        depth, seg = b.render(moved[0])
    finally:
        b.close()
    table = seg.reshape(-1) == SEG_TABLE
    true_pts, flat = depth_to_world(depth, moved[0])
    seen_pts, _ = depth_to_world(depth, cams[0])
    on_table = table[flat]
    assert np.abs(true_pts[on_table, 2]).max() < 0.003  # the moved camera itself is exact
    assert np.abs(seen_pts[on_table, 2]).mean() > 0.002  # the nominal rig sees a tilted table


def test_image_corruption_noise_dropout_and_edges():
    rng = np.random.default_rng(0)
    depth = np.full((64, 64), 1.0, np.float32)
    seg = np.full((64, 64), SEG_TABLE, np.int32)
    seg[20:40, 20:40] = SEG_OBJECT
    r = Randomizer(RandomizeOptions(depth_noise=0.002, depth_dropout=0.1, seg_edge_error=0.5))
    d2, s2 = r.corrupt(depth, seg, rng)
    lost = d2 == 0
    assert 0.1 <= lost.mean() < 0.2  # holes cover at least the asked fraction
    assert 0.0015 < np.std(d2[~lost] - 1.0) < 0.0025
    changed = s2 != seg
    assert changed.any()
    rows, cols = np.nonzero(changed)
    # only pixels within the edge band (2 px) of the square's boundary change
    dist_in = np.minimum.reduce([rows - 20, 39 - rows, cols - 20, 39 - cols])
    assert np.all(np.abs(dist_in + 0.5) <= 2.5)
    assert np.array_equal(depth, np.full((64, 64), 1.0, np.float32))  # inputs untouched


def test_image_only_randomisation_is_recorded_and_reproduces_the_frames():
    """Depth noise and segmentation errors alone draw nothing of the scene, yet the episode's
    record names them and holds the seed of the frames' noise: the same record, the same
    cloud."""
    opts = RandomizeOptions(depth_noise=0.002, depth_dropout=0.05, seg_edge_error=0.2)
    env = SgmpEnv(backend="mujoco", randomize=opts, **SMALL)
    try:
        obs, info = env.reset(seed=3)
        noise = info["randomization"]["image_noise"]
        assert noise["depth_noise"] == 0.002 and noise["seg_edge_error"] == 0.2
        assert isinstance(noise["seed"], int)
        json.dumps(info["randomization"])  # an episode record can hold it
        again, info2 = env.reset(seed=3)
        assert info2["randomization"] == info["randomization"]
        np.testing.assert_array_equal(again["points"], obs["points"])
        other, info3 = env.reset(seed=4)
        assert info3["randomization"]["image_noise"]["seed"] != noise["seed"]
    finally:
        env.close()
