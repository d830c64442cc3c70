import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from sgmp_bench.primitives import PrimitiveExecutor  # noqa: E402
from sgmp_bench.spec import SceneSpec, default_rig  # noqa: E402

# Backends whose engines CI installs. A backend listed here whose engine is missing fails.
BACKENDS = ["mujoco", "pybullet", "sapien"]


def make_backend(name: str, scene: SceneSpec):
    from sgmp_bench import registry

    return registry.resolve("backend", name)(scene)


@pytest.fixture(params=BACKENDS)
def backend_name(request):
    return request.param


@pytest.fixture
def scene():
    return SceneSpec(cameras=default_rig())


@pytest.fixture
def sim(backend_name, scene):
    """(backend, executor) with the hand at home; closed after the test."""
    b = make_backend(backend_name, scene)
    ex = PrimitiveExecutor(b, scene)
    ex.reset()
    yield b, ex
    b.close()


@pytest.fixture
def rng():
    return np.random.default_rng(0)
