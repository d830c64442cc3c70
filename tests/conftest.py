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
    from policies.common import ReplayBuffer, obs_arrays

    buf = ReplayBuffer(capacity, agent.cont_dim)
    obs, _ = env.reset(seed=seed)
    for _ in range(n):
        action, cont = agent.random_action(obs)
        nxt, r, term, _, _ = env.step(action)
        buf.add(
            obs_arrays(obs, agent.cfg),
            action["primitive"],
            action["point"],
            cont,
            r,
            term,
            obs_arrays(nxt, agent.cfg),
        )
        obs = nxt
    return buf


# ---- scheduling under pytest-xdist -----------------------------------------------------------
# Measured seconds per file (`pytest --durations=0` under `make test`, development VM);
# the per-test `cost` marks it replaced, summed, were off by up to 20x per file and left one
# worker idle for 17 s.
FILE_COST = {
    "test_agents.py": 88,  # with the propagation-equivalence and fused-twin tests
    "test_train.py": 31,
    "test_tasks.py": 26,
    "test_faults.py": 40,  # with the worker, full-disk, TensorBoard and fault-display tests
    "test_trained.py": 35,  # two small training runs, a fresh process, committed agents scored
    "test_envs.py": 30,  # two-env trials on the toy and on MuJoCo
    "test_transfer.py": 26,
    "test_grasp_planner.py": 110,
    "test_suite.py": 16,
    "test_render_parity.py": 16,
    "test_penetration.py": 14,
    "test_rebuild.py": 13,
    "test_parity.py": 9,
    "test_peer_success.py": 8,
    "test_oracle.py": 8,  # with a training run on the other core: 10.8 s
    "test_env.py": 6,
    "test_object_physics.py": 6,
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
