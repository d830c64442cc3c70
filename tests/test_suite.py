"""Strict suite loading and the command line."""

import json
import re
from pathlib import Path

import pytest
import yaml

from sgmp_bench import registry
from sgmp_bench.cli import main
from sgmp_bench.experiments.suite import SuiteError, SuiteWarning, load_suite

SUITES = Path(__file__).resolve().parents[1] / "suites"


def _assert_runnable(command: str) -> None:
    """A printed command's program can be started from this shell as printed."""
    import shlex
    import shutil

    program = shlex.split(command)[0]
    assert shutil.which(program) or Path(program).is_file(), command


def test_printed_commands_work_without_the_venv_on_path(monkeypatch):
    """A `make run` user has not activated .venv: the commands a run prints next must name the
    environment's own scripts by path when the shell would not find them (or find others)."""
    import sys

    from sgmp_bench.cli import console

    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    for script in ("sgmp-bench", "tensorboard"):
        cmd = console(script)
        _assert_runnable(cmd)
        assert str(Path(sys.executable).parent) in cmd, cmd


def _write(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", sorted(p.name for p in SUITES.glob("*.yaml")))
def test_every_committed_suite_validates_and_its_full_copy_reloads(name, tmp_path):
    """A run folder keeps the suite with every default written out (`Suite.to_dict`) and reads
    it back on resume: each default must pass the same checks as a value a user writes."""
    suite = load_suite(SUITES / name)
    assert suite.episodes >= 1
    copy = tmp_path / name
    copy.write_text(yaml.safe_dump(suite.to_dict(), sort_keys=False))
    assert load_suite(copy) == suite


def test_unknown_key_names_file_line_and_allowed(tmp_path):
    p = _write(tmp_path, "name: x\nepisods: 3\n")
    with pytest.raises(SuiteError) as e:
        load_suite(p)
    msg = str(e.value)
    assert f"{p}:2" in msg and "'episods'" in msg and "allowed:" in msg and "episodes" in msg


def test_nested_unknown_key_and_wrong_type(tmp_path):
    with pytest.raises(SuiteError, match=r":3: unknown key 'task_options.goal'"):
        load_suite(_write(tmp_path, "name: x\ntask_options:\n  goal: se2\n"))
    with pytest.raises(SuiteError, match=r":2: 'episodes' must be int"):
        load_suite(_write(tmp_path, "name: x\nepisodes: many\n"))
    with pytest.raises(
        SuiteError, match=r":2: 'task_options.goal_mode' is 'se4'; allowed: se2, se3"
    ):
        load_suite(_write(tmp_path, "name: x\ntask_options: {goal_mode: se4}\n"))
    with pytest.raises(SuiteError, match="must be >= 1"):
        load_suite(_write(tmp_path, "name: x\nepisodes: 0\n"))


def test_unknown_backend_policy_task_and_missing_name(tmp_path):
    with pytest.raises(SuiteError, match=r":2: unknown backend 'bulletx'; allowed: .*mujoco"):
        load_suite(_write(tmp_path, "name: x\nbackends: [bulletx]\n"))
    with pytest.raises(SuiteError, match="unknown policy 'oracle'"):
        load_suite(_write(tmp_path, "name: x\npolicies: [oracle]\n"))
    with pytest.raises(SuiteError, match="unknown task 'Lift-v9'"):
        load_suite(_write(tmp_path, "name: x\ntask: Lift-v9\n"))
    with pytest.raises(SuiteError, match="missing required key"):
        load_suite(_write(tmp_path, "episodes: 2\n"))


def test_overrides_are_validated_too(tmp_path):
    p = _write(tmp_path, "name: x\n")
    s = load_suite(p, ["episodes=7", "task_options.goal_mode=se3"])
    assert s.episodes == 7 and s.task_options["goal_mode"] == "se3"
    with pytest.raises(SuiteError, match=r"--set episodes=lots"):
        load_suite(p, ["episodes=lots"])
    # an override of a list is blamed for its items' problems, not the file's replaced line
    p = _write(tmp_path, "name: x\nbackends:\n  - mujoco\n")
    with pytest.raises(SuiteError, match=r"\(--set backends=\[bullet\]\): unknown backend"):
        load_suite(p, ["backends=[bullet]"])


def test_cli_bad_suite_exits_2_before_simulating(tmp_path, capsys):
    p = _write(tmp_path, "name: x\nbackends: [nope]\n")
    out = tmp_path / "run"
    assert main(["run", str(p), "--out", str(out)]) == 2
    assert "unknown backend 'nope'" in capsys.readouterr().err
    assert not out.exists()


def test_missing_engine_names_the_package():
    registry.register("backend", "ghost", "backends.ghost_engine:Ghost", requires=("ghost-sim",))
    try:
        with pytest.raises(registry.RegistryError, match="pip install ghost-sim"):
            registry.resolve("backend", "ghost")
    finally:
        del registry.BACKENDS["ghost"]


def test_cli_smoke_run_writes_summary(tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(SUITES / "smoke.yaml"), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"suite", "version", "machine", "results"}
    rows = {r["policy"]: r for r in summary["results"]}
    assert set(rows) == {"scripted", "random"}
    for r in rows.values():
        assert r["episodes"] == 2 and r["backend"] == "mujoco" and r["train_backend"] is None
        lo, hi = r["success_ci95"]
        assert 0 <= lo <= r["success_rate"] <= hi <= 1
        assert r["primitive_steps_per_s"] > 0
    episodes = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 4
    assert {
        "task",
        "backend",
        "policy",
        "seed",
        "success",
        "return",
        "steps",
        "primitives",
        "wall_s",
    } <= set(episodes[0])
    assert (out / "suite.yaml").exists()


def test_cli_trains_learning_agents_and_tags_their_rows(tmp_path, capfd):
    out = tmp_path / "run"
    assert main(["run", str(SUITES / "smoke-train.yaml"), "--out", str(out)]) == 0
    # progress off a terminal (here, and in the two worker processes): plain labelled lines
    cap = capfd.readouterr()
    assert "\r" not in cap.err
    for agent in ("hacman_pp", "pdqn", "raps", "hacman_logit"):
        assert f"train {agent} seed 0 on mujoco (24 steps)" in cap.err
        assert f"train {agent} s0: 24/24" in cap.err
        assert f"evaluate {agent} s0 at step 12: 2/2" in cap.err
        assert f"evaluate {agent}/s0 on DoubleBin-v0/mujoco" in cap.err
    stages = sorted(int(x.split("/")[0][1:]) for x in cap.err.split() if x.endswith("/8]"))
    assert stages == list(range(1, 9))  # 4 trials, then 4 evaluation cells
    assert "mean return" in cap.out and "total wall time" in cap.out
    nxt = next(line for line in cap.out.splitlines() if line.startswith("next: "))
    assert nxt.endswith(f" report {out}")
    _assert_runnable(nxt.removeprefix("next: ").removesuffix(f" report {out}"))
    summary = json.loads((out / "summary.json").read_text())
    rows = {r["policy"]: r for r in summary["results"]}
    assert set(rows) == {"hacman_pp", "pdqn", "raps", "hacman_logit"}
    for r in rows.values():
        assert r["train_backend"] == "mujoco" and r["train_seeds"] == [0]
        assert r["episodes"] == 2
    for agent in rows:
        run = out / "train" / agent / "mujoco" / "suite" / "seed0"
        assert (run / "done.json").exists() and (run / "agent.pt").exists()
        # its card carries the run's scores of it, episode by episode
        held = json.loads((run / "card.json").read_text())["heldout"]
        assert held["episodes"] == 2 and len(held["scores"]["mujoco"]["per_episode"]) == 2
    assert (out / "learning_curves.csv").exists()  # plotted by the report
    # a finished run resumes by loading the trained agents instead of training again
    assert main(["run", "--resume", str(out), "--quiet"]) == 0


def test_agent_options_are_validated(tmp_path):
    text = "name: x\npolicies: [hacman_pp]\nagent_options:\n  hacman_pp: {lr: fast}\n"
    with pytest.raises(SuiteError, match=r":4: 'agent_options.hacman_pp.lr' must be float"):
        load_suite(_write(tmp_path, text))
    text = "name: x\npolicies: [scripted]\nagent_options:\n  scripted: {lr: 0.1}\n"
    with pytest.raises(SuiteError, match="'scripted' is not a learning agent"):
        load_suite(_write(tmp_path, text))
    # a learning agent the suite does not run (a narrowing --set policies=...): warned, ignored
    text = "name: x\npolicies: [hacman_pp]\nagent_options:\n  pdqn: {lr: 0.1}\n"
    with pytest.warns(SuiteWarning, match=":4: pdqn is not among this suite's policies"):
        assert load_suite(_write(tmp_path, text)).policies == ("hacman_pp",)
    text = "name: x\npolicies: [hacman_pp]\nagent_options:\n  hacmanpp: {lr: 0.1}\n"
    with pytest.raises(SuiteError, match="'hacmanpp' is not a learning agent"):  # a typo
        load_suite(_write(tmp_path, text))
    # an optional option: a number or null, nothing else
    for value, ok in (("-20", True), ("null", True), ("low", False)):
        text = f"name: x\npolicies: [hacman_pp]\nagent_options:\n  hacman_pp: {{td_min: {value}}}\n"
        if ok:
            load_suite(_write(tmp_path, text))
        else:
            with pytest.raises(SuiteError, match="'agent_options.hacman_pp.td_min' must be float"):
                load_suite(_write(tmp_path, text))


def test_an_engine_fault_fails_one_episode_and_the_run_goes_on(tmp_path, monkeypatch):
    from sgmp_bench.env import SgmpEnv

    real_step, calls = SgmpEnv.step, {"n": 0}

    def flaky(self, action):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("engine fault")
        return real_step(self, action)

    monkeypatch.setattr(SgmpEnv, "step", flaky)
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                str(SUITES / "smoke.yaml"),
                "--out",
                str(out),
                "--quiet",
                "--set",
                "policies=[scripted]",
                "--set",
                "episodes=3",
            ]
        )
        == 0
    )
    row = json.loads((out / "summary.json").read_text())["results"][0]
    assert row["episodes"] == 3 and row["errors"] == 1
    lines = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["error"] is not None for r in lines] == [True, False, False]


def test_multi_task_suite_is_validated_per_task(tmp_path):
    head = "name: x\npolicies: [scripted]\ntasks:\n"
    with pytest.raises(SuiteError, match=r":5: unknown task 'Nope-v0'"):
        load_suite(_write(tmp_path, head + "  - {task: DoubleBin-v0}\n  - {task: Nope-v0}\n"))
    with pytest.raises(
        SuiteError, match=r"unknown key 'tasks\[0\].task_options.goal_mode' for Door"
    ):
        load_suite(_write(tmp_path, head + "  - {task: Door-v0, task_options: {goal_mode: se2}}\n"))
    with pytest.raises(SuiteError, match=r":4: 'tasks\[0\].task_options.open_angle' must be <= "):
        load_suite(_write(tmp_path, head + "  - {task: Door-v0, task_options: {open_angle: 9}}\n"))
    # a relation between options, checked by the task's Config
    bad = "  - {task: Door-v0, task_options: {open_angle: 0.1, start_angle_max: 0.2}}\n"
    with pytest.raises(SuiteError, match=r"Door-v0: start_angle_max must be under open_angle"):
        load_suite(_write(tmp_path, head + bad))
    with pytest.raises(SuiteError, match="labels must be unique"):
        load_suite(_write(tmp_path, head + "  - {task: Door-v0}\n  - {task: Door-v0}\n"))
    with pytest.raises(SuiteError, match="either 'task'"):
        load_suite(_write(tmp_path, "name: x\ntask: Door-v0\ntasks:\n  - {task: Door-v0}\n"))
    with pytest.raises(SuiteError, match="learning agents train on one task"):
        load_suite(
            _write(
                tmp_path,
                "name: x\npolicies: [hacman_pp]\ntasks:\n  - {task: Door-v0}\n"
                "  - {task: DoubleBin-v0}\n",
            )
        )


def test_multi_task_run_writes_one_row_per_task(tmp_path):
    p = _write(
        tmp_path,
        "name: two\npolicies: [scripted]\nepisodes: 1\n"
        "observation: {camera_size: 64, n_object_points: 32, n_background_points: 64}\n"
        "tasks:\n  - {task: Door-v0}\n"
        "  - {task: DoubleBin-v0, task_options: {goal_mode: se3}, label: doublebin-se3}\n",
    )
    out = tmp_path / "run"
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    rows = json.loads((out / "summary.json").read_text())["results"]
    assert [(r["task"], r["policy"], r["episodes"]) for r in rows] == [
        ("Door-v0", "scripted", 1),
        ("doublebin-se3", "scripted", 1),
    ]
    assert rows[0]["success_rate"] == 1.0  # the door oracle opens it every time


def test_suite_values_parse_as_yaml_safe_load_parses_them():
    """The line-recording loader builds every scalar (ints, floats, booleans, nulls, quoted
    strings, dates, YAML 1.1's hex and underscores) exactly as yaml.safe_load does."""
    import yaml

    from sgmp_bench.experiments.suite import _plain

    text = (
        "a: 1\nb: 2.5\nc: true\nd: null\ne: '3'\nf: 1e-3\ng: [1, x, 0x10, ~, 2026-12-16]\n"
        "h: {i: -.inf, j: yes, k: 'no'}\nl: 0.0003\nm: 1_000\nn: &x [1, 2]\no: *x\n"
    )
    lines: dict = {}
    assert _plain(yaml.compose(text), "", lines, [1000]) == yaml.safe_load(text)
    assert lines["h.k"] == 8 and lines["o"] == 11


ROOT = SUITES.parent
WITH_CHECKPOINTS = sorted(
    p.name for p in SUITES.glob("*.yaml") if "checkpoints:" in p.read_text(encoding="utf-8")
)


@pytest.mark.parametrize("name", WITH_CHECKPOINTS)
def test_committed_checkpoints_fit_the_suites_that_score_them(name, monkeypatch):
    """A suite that scores committed agents (transfer.checkpoints) must describe the trials they
    were trained in: the fingerprint check passes and each agent loads and acts."""
    from sgmp_bench.env import SgmpEnv
    from sgmp_bench.experiments.pipeline import RUN_VARIANT, Trial, load_agent

    monkeypatch.chdir(ROOT)  # the committed paths are relative to the project root
    suite = load_suite(SUITES / name)
    assert suite.transfer.checkpoints
    o = suite.observation
    env = SgmpEnv(
        task=suite.task,
        backend="fake",
        task_options=dict(suite.task_options),
        camera_size=64,
        n_object_points=o.n_object_points,
        n_background_points=o.n_background_points,
        hand=o.hand,
    )
    obs, _ = env.reset(seed=0)
    for key, folder in suite.transfer.checkpoints.items():
        agent, backend, variant, seed = key.split("/")
        assert agent in suite.policies, key
        t = Trial(agent, backend, variant, int(seed.removeprefix("seed")))
        policy = load_agent(suite, t, Path(folder), transfer=variant != RUN_VARIANT)
        action, _ = policy.act(obs, explore=False)
        assert obs["valid_primitives"][action["primitive"]], (key, action)


def test_validate_reports_every_problem_of_a_suite_at_once(tmp_path, capsys):
    from sgmp_bench.cli import main

    path = tmp_path / "s.yaml"
    path.write_text(
        "name: s\ntask: LiftCube-v0\nbackends: [mujoco]\npolicies: [hacman_pp]\n"
        "episodes: -3\ncolour: blue\ntrain: {steps: lots, updates_per_step: 0.5}\n"
    )
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:5: 'episodes' must be >= 1, got -3" in err
    assert f"{path}:6: unknown key 'colour'" in err
    assert f"{path}:7: 'train.steps' must be int, got 'lots'" in err


def test_the_committed_json_schema_is_current_and_accepts_every_suite():
    """suites/schema.json (for editors) is what `sgmp-bench schema` writes, every committed
    suite passes it, and it refuses what the loader refuses by type, range and key."""
    import jsonschema

    from sgmp_bench.experiments.suite import suite_schema

    committed = json.loads((SUITES / "schema.json").read_text())
    assert committed == suite_schema(), "run: sgmp-bench schema --out suites/schema.json"
    check = jsonschema.Draft202012Validator(committed)
    for path in sorted(SUITES.glob("*.yaml")):
        errors = [e.message for e in check.iter_errors(yaml.safe_load(path.read_text()))]
        assert not errors, (path.name, errors)
    bad = {
        "name": "s",
        "task": "LiftCube-v0",
        "episodes": -3,
        "colour": "blue",
        "train": {"steps": "lots"},
    }
    assert len(list(check.iter_errors(bad))) == 3


def test_every_committed_run_folder_suite_loads_back():
    """A run folder's suite.yaml is what `--resume`, `report` and a rerun read: each committed
    one loads (a suite with `tasks:` once could not: the run wrote a default `task` beside
    them). Only a transfer.checkpoints folder that lived outside the repository may be gone."""
    results = SUITES.parent / "results"
    for path in sorted(results.rglob("suite.yaml")):
        try:
            load_suite(path)
        except SuiteError as exc:
            gone = re.search(r": (/tmp/\S+) is not a finished training run", str(exc))
            assert gone, (path, str(exc))


@pytest.mark.parametrize(
    "option, why",
    [
        ("temperature: 0", "temperature must be positive"),
        ("lr: -0.1", "lr must be positive"),
        ("net: huge", "net must be one of"),
        ("gamma: 5", r"gamma must be in \[0, 1\]"),
        ("tau: -1", "tau must be positive"),
        ("norm: bogus", "norm must be"),
        ("actor_weighting: bogus", "actor_weighting must be"),
        ("bc_weight: -1", "bc_weight must be >= 0"),
    ],
)
def test_agent_options_out_of_range_are_named_before_anything_runs(tmp_path, option, why):
    text = f"name: x\npolicies: [hacman_pp]\nagent_options:\n  hacman_pp: {{{option}}}\n"
    with pytest.raises(SuiteError, match=f":4: agent_options.hacman_pp: {why}"):
        load_suite(_write(tmp_path, text))


def test_the_hyperparameters_know_every_network_size():
    from policies.networks import NET_SIZES
    from sgmp_bench.hyper import NET_NAMES

    assert sorted(NET_NAMES) == sorted(NET_SIZES)


def test_a_suite_path_that_is_no_regular_file_is_refused_without_reading(tmp_path):
    import os

    fifo = tmp_path / "suite.yaml"
    os.mkfifo(fifo)  # reading it would block for ever
    with pytest.raises(SuiteError, match="not a regular file"):
        load_suite(fifo)
    with pytest.raises(SuiteError, match="not a regular file"):
        load_suite(tmp_path)


def test_the_printed_next_command_names_the_run_folder_from_anywhere(tmp_path, monkeypatch, capsys):
    """A relative --out is printed absolute, so the next command works from any directory."""
    monkeypatch.chdir(tmp_path)
    suite = str(SUITES / "smoke.yaml")
    assert main(["run", suite, "--out", "rel", "--quiet", "--set", "backends=[fake]"]) == 0
    nxt = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("next: "))
    assert nxt.endswith(f" report {tmp_path / 'rel'}")
