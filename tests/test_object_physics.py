"""Every object of every split, dropped into a bin on every backend, comes to rest there.

Per (backend, object): one backend, two drops in random orientations, the object's farthest
point 2 cm above the floor.
Each drop must settle (`settle` returns before its max_time), end with its pose inside the bin,
penetrate the floor by at most 5 mm (the lowest model vertex) and then move less than 2 mm over
a further 0.5 s. A case that fails because of a known engine defect, not the object, is a strict
xfail naming the defect (one case: see KNOWN).
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sgmp_bench.objects import SPLITS, get_object, split_objects
from sgmp_bench.spec import SceneSpec
from sgmp_bench.tasks.base import object_pose, settle
from tests.conftest import BACKENDS, make_backend

ALL = [n for s in SPLITS for n in split_objects(s)]
MAX_TIME = 4.0
DROPS = 2

# Known engine defects, observed on this test's drops (deterministic per machine). strict: a fix
# shows up as a failure (XPASS), so the entry is removed, not forgotten. The last one (MuJoCo:
# bowl_01's thin base hull left 5.8 mm inside the bin floor) went with MuJoCo's stiffer contacts
# (backends/mujoco.py, CONTACT_SOLIMP).
KNOWN: dict[tuple[str, str], str] = {}


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("backend_name", BACKENDS)
def test_drop_into_bin(backend_name, name, request):
    reason = KNOWN.get((backend_name, name))
    if reason:
        request.applymarker(pytest.mark.xfail(reason=reason, strict=True))
    obj = get_object(name)
    scene = SceneSpec(objects=(obj,), cameras=())
    b = make_backend(backend_name, scene)
    try:
        bin0 = scene.bins[0]
        lo, hi = bin0.inner_bounds()
        local = obj.local_vertices()
        reach = float(np.linalg.norm(local, axis=1).max())
        rng = np.random.default_rng(ALL.index(name))
        for k in range(DROPS):
            x, y, z, w = Rotation.random(random_state=rng).as_quat()
            pos = np.r_[bin0.center_xy, bin0.floor_z + reach + 0.02]
            b.set_object_pose(obj.name, pos, np.array([w, x, y, z]))
            steps = settle(b, obj.name, max_time=MAX_TIME)
            what = f"{name} on {backend_name}, drop {k}"
            assert steps < round(MAX_TIME / b.timestep), f"{what}: still moving after {MAX_TIME} s"
            rest = object_pose(b, obj.name)
            assert np.all(rest.pos[:2] >= lo) and np.all(rest.pos[:2] <= hi), f"{what}: left"
            lowest = rest.apply(local)[:, 2].min()
            assert lowest >= bin0.floor_z - 0.005, f"{what}: {bin0.floor_z - lowest:.4f} m deep"
            b.step(round(0.5 / b.timestep))
            moved = np.linalg.norm(
                object_pose(b, obj.name).apply(local) - rest.apply(local), axis=1
            )
            assert moved.max() < 0.002, f"{what}: moved {moved.max():.4f} m at rest"
    finally:
        b.close()
