"""Every object of every split, dropped into a bin on every backend, comes to rest there.

Per (backend, object): one backend, two drops in random orientations from where DoubleBin's
reset drops objects (`drop_position`: anywhere 6 cm from the walls, 5 cm + half the object's
size above the floor). Each drop must settle (`settle` returns before its max_time), end with
its pose inside the bin, no deeper than 5 mm in the floor or a wall (`penetration.check`, as the
env checks every step) and then move less than 2 mm over a further 0.5 s. (Dropped at the bin's
centre from 2 cm, as this test did before, MuJoCo's libccd collider passed while it flung 8 of
88 DoubleBin resets out of the bins.) A case that fails because of a known engine defect, not
the object, is a strict xfail naming the defect (none now: see KNOWN).
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sgmp_bench import penetration
from sgmp_bench.backend import SimulationError
from sgmp_bench.objects import SPLITS, get_object, split_objects
from sgmp_bench.spec import SceneSpec
from sgmp_bench.tasks.base import object_pose, settle
from sgmp_bench.tasks.doublebin import drop_position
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
        rng = np.random.default_rng(ALL.index(name))
        for k in range(DROPS):
            x, y, z, w = Rotation.random(random_state=rng).as_quat()
            quat = np.array([w, x, y, z])
            b.set_object_pose(obj.name, drop_position(obj, bin0, quat, rng, 0.06, 0.05), quat)
            steps = settle(b, obj.name, max_time=MAX_TIME)
            what = f"{name} on {backend_name}, drop {k}"
            assert steps < round(MAX_TIME / b.timestep), f"{what}: still moving after {MAX_TIME} s"
            try:
                penetration.check(b, scene)
            except SimulationError as exc:
                pytest.fail(f"{what}: {exc}")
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
