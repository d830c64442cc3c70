import collections
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# the kinematic test engine (tests/fake_backend.py), backend "fake", in this process and in every
# process a test starts (command lines, worker pools)
os.environ["SGMP_BENCH_PLUGINS"] = "tests.fake_backend"
# under pytest-xdist (make test) each worker process gets one core: one torch thread each
if "PYTEST_XDIST_WORKER" in os.environ:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import tests.fake_backend  # noqa: E402,F401  (registers "fake" where sgmp_bench came first)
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


def filled_buffer(agent, env, n: int = 96, seed: int = 0, capacity: int = 256):
    """A replay buffer holding `n` transitions of the agent's random actions in `env`."""
    from policies.common import obs_arrays

    buf = agent.new_buffer(capacity)
    obs, _ = env.reset(seed=seed)
    for _ in range(n):
        action, cont = agent.random_action(obs)
        nxt, r, term, trunc, info = env.step(action)
        buf.add(
            obs_arrays(obs, agent.cfg),
            action["primitive"],
            action["point"],
            cont,
            r,
            term,
            obs_arrays(nxt, agent.cfg),
            ended=term or trunc,
            failed=term and not info.get("success", False),
        )
        obs = nxt
    return buf


# ---- scheduling under pytest-xdist -----------------------------------------------------------
# Measured seconds per file (`pytest --durations=0` under `make test`, development VM, quiet);
# the per-test `cost` marks it replaced, summed, were off by up to 20x per file and left one
# worker idle for 17 s.
FILE_COST = {  # `make test` on 2026-12-24, the tests in random order within each file
    "test_grasp_planner.py": 136,
    "test_rebuild.py": 70,
    "test_agents.py": 68,
    "test_train.py": 45,
    "test_demos.py": 45,
    "test_faults.py": 44,
    "test_transfer.py": 39,
    "test_penetration.py": 28,
    "test_tasks.py": 22,
    "test_envs.py": 20,
    "test_suite.py": 19,
    "test_env.py": 18,
    "test_trained.py": 18,
    "test_oracle.py": 13,
    "test_peer_success.py": 10,
    "test_contacts.py": 10,
    "test_render_parity.py": 8,
    "test_object_physics.py": 7,
    "test_scripts.py": 5,
    "test_returns.py": 12,
    "test_cloud_speed_equivalence.py": 5,
}
PER_TEST_COST = 0.15  # seconds: what a test of a file not in FILE_COST takes here, roughly


def pytest_collection_modifyitems(session, config, items):
    """Files in decreasing order of their expected run time, tests within a file in their
    written order. `make test` hands whole files to its two workers (`--dist loadfile`), in
    collection order: with the alphabetical order the heaviest file (the toy learning test)
    came near the end and ran alone while the other worker idled. Longest first keeps the two
    workers' totals close. A file's expected time is FILE_COST's, else PER_TEST_COST per test."""
    counts = collections.Counter(item.fspath.strpath for item in items)
    cost = {f: FILE_COST.get(os.path.basename(f), PER_TEST_COST * n) for f, n in counts.items()}
    order = {f: n for n, f in enumerate(sorted(cost, key=lambda f: -cost[f]))}
    items.sort(key=lambda item: order[item.fspath.strpath])  # stable: written order kept
