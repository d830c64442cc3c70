"""README.md's "Adding a task" block is a working task: written to a module of its own, imported
as a plugin, it registers a task, its oracle and its gymnasium id, and its oracle solves it on
every engine."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium
import pytest

from policies.scripted import ScriptedPolicy
from sgmp_bench import registry
from sgmp_bench.experiments.evaluation import run_episode
from tests.conftest import BACKENDS

README = Path(__file__).resolve().parents[1] / "README.md"


def _task_block() -> str:
    text = README.read_text()
    section = text.split("## Adding a task", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    (block,) = [b for b in blocks if b.startswith("# my_tasks.py")]
    return block


@pytest.fixture(scope="module")
def my_tasks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plugin")
    (folder / "my_tasks.py").write_text(_task_block())
    sys.path.insert(0, str(folder))
    try:
        import my_tasks  # noqa: F401

        yield folder
    finally:
        sys.path.remove(str(folder))
        registry.TASKS.pop("RaiseCube-v0", None)
        gymnasium.registry.pop("sgmp/RaiseCube-v0", None)
        sys.modules.pop("my_tasks", None)


@pytest.mark.parametrize("backend", ["fake", *BACKENDS])
def test_readme_task_registers_and_its_oracle_solves_it(my_tasks, backend):
    assert gymnasium.spec("sgmp/RaiseCube-v0").max_episode_steps == 2
    env = gymnasium.make(
        "sgmp/RaiseCube-v0",
        backend=backend,
        camera_size=64,
        n_object_points=32,
        n_background_points=96,
    )
    try:
        recs = [run_episode(env, ScriptedPolicy(), seed) for seed in range(2)]
        assert all(r["success"] for r in recs), [r["primitives"] for r in recs]
    finally:
        env.close()
    with pytest.raises(ValueError, match="height must be <= 0.4"):
        registry.make_task("RaiseCube-v0", {"height": 1.0})


def test_readme_task_runs_as_a_plugin_from_the_command_line(my_tasks, tmp_path):
    suite = tmp_path / "raise.yaml"
    suite.write_text(
        "name: raise\ntask: RaiseCube-v0\nbackends: [fake]\npolicies: [scripted]\nepisodes: 2\n"
        "observation: {camera_size: 48, n_object_points: 32, n_background_points: 96}\n"
    )
    env = {"SGMP_BENCH_PLUGINS": "tests.fake_backend,my_tasks", "PYTHONPATH": str(my_tasks)}
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "sgmp_bench",
            "run",
            str(suite),
            "--out",
            str(tmp_path / "r"),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        cwd=README.parent,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    (row,) = json.loads((tmp_path / "r" / "summary.json").read_text())["results"]
    assert row["task"] == "RaiseCube-v0" and row["success_rate"] == 1.0, row


def test_the_sgmp_bench_script_finds_a_plugin_in_the_working_directory(my_tasks, tmp_path):
    """README's plugin example with the installed script (not `python -m`), run from the folder
    that holds the plugin, with nothing on PYTHONPATH."""
    suite = tmp_path / "raise.yaml"
    suite.write_text("name: raise\ntask: RaiseCube-v0\npolicies: [scripted]\nepisodes: 2\n")
    script = Path(sys.executable).with_name("sgmp-bench")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [str(script), "validate", str(suite)],
        capture_output=True,
        text=True,
        env={**env, "SGMP_BENCH_PLUGINS": "my_tasks"},
        cwd=my_tasks,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "RaiseCube-v0" in out.stdout
