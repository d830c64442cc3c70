"""Faults a run must survive or refuse: kills during training and evaluation, a full
disk, damaged files, foreign and locked run folders, hostile names in reports, bad input.

Each test provokes the fault for real (a SIGKILL from outside, a write that fails with ENOSPC, a
truncated file) and checks what is left: the data written before it, the message, the exit
status."""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from sgmp_bench.experiments.rundir import RunError
from sgmp_bench.experiments.suite import TrainOptions
from sgmp_bench.experiments.training import TrainingInterrupted, train_agent
from sgmp_bench.toy import ToyPointEnv

ROOT = Path(__file__).resolve().parents[1]
HYPER = {"batch_size": 8}
CFG = TrainOptions(steps=45, random_steps=6, eval_every=15, eval_episodes=3, checkpoint_every=10)


class ThreeStepToy(ToyPointEnv):
    """The toy with three-step episodes (truncated), so that steps fall inside episodes; sends
    this process SIGINT at its `at`-th step, as Ctrl-C would."""

    def __init__(self, at: int | None = None):
        super().__init__(8, 8)
        self.at, self.calls, self.t = at, 0, 0

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.calls += 1
        self.t += 1
        if self.calls == self.at:
            os.kill(os.getpid(), signal.SIGINT)
        obs, r, _, _, info = super().step(action)
        return obs, r, False, self.t >= 3, info


def _weights(run: Path) -> dict[str, torch.Tensor]:
    state = torch.load(run / "agent.pt", weights_only=True)
    return {f"{net}.{k}": v for net in ("actor", "critic") for k, v in state[net].items()}


def _curve(run: Path) -> list[tuple]:
    rows = csv.DictReader(open(run / "curve.csv"))
    return [(r["step"], r["episodes"], r["success_rate"], r["mean_return"]) for r in rows]


def _episodes(run: Path) -> list[dict]:
    return [json.loads(line) for line in open(run / "train_episodes.jsonl")]


def _tensorboard(run: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar TensorBoard shows for the run (purged events hidden, as it hides them)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


def _assert_same_run(a: Path, b: Path) -> None:
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    assert _curve(a) == _curve(b)
    assert _episodes(a) == _episodes(b)
    ta, tb = _tensorboard(a), _tensorboard(b)
    assert ta.keys() == tb.keys()
    for tag in ta:  # no point lost at a checkpoint's step, none twice after a kill
        assert ta[tag] == tb[tag], tag


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run every interrupted one is compared with."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("ref") / "run"
    train_agent("pdqn", ThreeStepToy, CFG, run, HYPER, progress=False)
    return run


def test_an_interrupt_mid_episode_resumes_to_the_uninterrupted_run(tmp_path, reference):
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted, match="at step 18"):  # step 17 is mid-episode
        train_agent("pdqn", lambda: ThreeStepToy(17), CFG, run, HYPER, progress=False)
    train_agent("pdqn", ThreeStepToy, CFG, run, HYPER, resume=True, progress=False)
    _assert_same_run(run, reference)


def test_a_resume_within_the_same_second_is_read_after_the_attempt_it_continues(
    tmp_path, reference
):
    """TensorBoard orders a run's event files by name (creation second, host, process id): the
    interrupted attempt's file named as a process of higher id would name it this second (a
    SIGKILLed worker whose run is resumed at once) must still be read first."""
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):
        train_agent("pdqn", lambda: ThreeStepToy(17), CFG, run, HYPER, progress=False)
    (old,) = (run / "tb").glob("events.out.tfevents.*")
    m = re.match(r"(events\.out\.tfevents\.)\d+(\..+\.)\d+(\.\d+.*)$", old.name)
    old.rename(old.with_name(f"{m[1]}{int(time.time()):010d}{m[2]}99999999{m[3]}"))
    train_agent("pdqn", ThreeStepToy, CFG, run, HYPER, resume=True, progress=False)
    _assert_same_run(run, reference)


TRAIN_SCRIPT = """
import sys, torch
sys.path.insert(0, {root!r})
from tests.test_faults import CFG, HYPER, ThreeStepToy
from sgmp_bench.experiments.training import train_agent
import dataclasses
torch.set_num_threads(1)
cfg = dataclasses.replace(CFG, steps=100_000)  # runs until killed
train_agent("pdqn", ThreeStepToy, cfg, __import__("pathlib").Path({run!r}), HYPER, progress=False)
"""


def test_a_sigkill_during_training_resumes_without_duplicates(tmp_path, reference):
    run = tmp_path / "run"
    code = TRAIN_SCRIPT.format(root=str(ROOT), run=str(run))
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT)
    latest = run / "checkpoints" / "latest"
    deadline = time.time() + 120
    # kill it once a checkpoint is on disk and more episodes were logged after it
    while time.time() < deadline and proc.poll() is None:
        if latest.exists() and len(_episodes(run)) >= 9:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the training process ended by itself"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    logged = len(_episodes(run))
    killed_at = json.loads(
        json.dumps(
            torch.load(
                run / "checkpoints" / latest.read_text().strip() / "state.pt", weights_only=True
            )["step"]
        )
    )
    assert 9 <= logged and killed_at < CFG.steps
    train_agent("pdqn", ThreeStepToy, CFG, run, HYPER, resume=True, progress=False)
    ids = [e["episode"] for e in _episodes(run)]
    assert ids == list(range(15))  # 45 steps of 3-step episodes, none twice
    # the killed process ran a longer schedule, identical up to its checkpoint (same seeds and
    # intervals; its larger buffer capacity is never reached): the resumed run is the reference
    _assert_same_run(run, reference)


def test_a_full_disk_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    import sgmp_bench.experiments.training as train_mod

    run = tmp_path / "run"
    cfg = TrainOptions(steps=30, random_steps=6, eval_every=30, eval_episodes=1, checkpoint_every=9)
    real_save = torch.save
    calls = {"n": 0}

    def save(obj, f, *a, **k):  # the disk fills up at the second checkpoint
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(obj, f, *a, **k)

    monkeypatch.setattr(torch, "save", save)
    with pytest.raises(RunError, match="disk is full"):
        train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, progress=False)
    monkeypatch.setattr(torch, "save", real_save)
    names = sorted(p.name for p in (run / "checkpoints").iterdir())
    assert names == ["latest", "step-000000009"]  # the first checkpoint, whole; no debris
    state = train_mod.load_checkpoint(run, _buffer())
    assert state["step"] == 9
    train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, resume=True, progress=False)
    assert json.loads((run / "done.json").read_text())["step"] == 30


def _buffer():
    from policies.common import ReplayBuffer
    from policies.pdqn import PDQN

    return ReplayBuffer(100, PDQN.cont_dim)


@pytest.mark.parametrize("victim", ["state.pt", "buffer.npz"])
def test_a_damaged_checkpoint_is_named(tmp_path, victim):
    run = tmp_path / "run"
    cfg = TrainOptions(steps=12, random_steps=6, eval_every=12, eval_episodes=1, checkpoint_every=6)
    with pytest.raises(TrainingInterrupted):
        train_agent("pdqn", lambda: ThreeStepToy(8), cfg, run, HYPER, progress=False)
    folder = run / "checkpoints" / (run / "checkpoints" / "latest").read_text().strip()
    data = (folder / victim).read_bytes()
    (folder / victim).write_bytes(data[: len(data) // 2])
    with pytest.raises(RunError, match=f"{victim} is damaged.*delete"):
        train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, resume=True, progress=False)


class _Planted:
    """A pickle that runs code when loaded: it would create the file named `marker`."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.mark.parametrize("victim", ["state.pt", "agent.pt"])
def test_a_planted_pickle_is_refused_without_running(tmp_path, victim):
    import torch

    from sgmp_bench.experiments.training import load_trained

    run = tmp_path / "run"
    cfg = TrainOptions(steps=12, random_steps=6, eval_every=12, eval_episodes=1, checkpoint_every=6)
    marker = tmp_path / "pwned"
    if victim == "state.pt":
        with pytest.raises(TrainingInterrupted):
            train_agent("pdqn", lambda: ThreeStepToy(8), cfg, run, HYPER, progress=False)
        folder = run / "checkpoints" / (run / "checkpoints" / "latest").read_text().strip()
        torch.save({"agent": _Planted(str(marker))}, folder / "state.pt")
        with pytest.raises(RunError, match="state.pt is damaged"):
            train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, resume=True, progress=False)
    else:
        train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, progress=False)
        assert load_trained("pdqn", run, 8, HYPER, 0) is not None  # a plain one loads
        torch.save({"actor": _Planted(str(marker))}, run / "agent.pt")
        with pytest.raises(RunError, match="agent.pt is damaged"):
            load_trained("pdqn", run, 8, HYPER, 0)
    assert not marker.exists()


def test_another_agent_s_weights_are_named_not_a_traceback(tmp_path):
    from sgmp_bench.experiments.training import load_trained

    run = tmp_path / "run"
    cfg = TrainOptions(steps=6, random_steps=6, eval_every=6, eval_episodes=1, checkpoint_every=6)
    train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, progress=False)
    with pytest.raises(RunError, match="does not hold a raps agent"):
        load_trained("raps", run, 8, HYPER, 0)


def test_a_trial_trained_with_another_configuration_is_refused(tmp_path):
    run = tmp_path / "run"
    cfg = TrainOptions(steps=6, random_steps=6, eval_every=6, eval_episodes=1, checkpoint_every=6)
    train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, progress=False, config={"steps": 6})
    with pytest.raises(RunError, match="another configuration .*steps: 6 vs 40"):
        train_agent("pdqn", ThreeStepToy, cfg, run, HYPER, progress=False, config={"steps": 40})


# ---- the run pipeline ------------------------------------------------------------------------
SUITE = """
name: faults
task: LiftCube-v0
observation: {camera_size: 64, n_object_points: 32, n_background_points: 64}
backends: [mujoco]
policies: [scripted]
episodes: 6
"""


def _suite(tmp_path: Path, extra: str = "", name: str = "suite.yaml") -> Path:
    path = tmp_path / name
    path.write_text(SUITE + extra)
    return path


def _cli(*args: str) -> int:
    from sgmp_bench.cli import main

    return main([*args, "--quiet"] if args[0] == "run" else list(args))


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in open(out / "episodes.jsonl")]


def test_a_sigkill_during_evaluation_keeps_the_finished_episodes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "sgmp_bench", "run", str(_suite(tmp_path)), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--quiet"], cwd=ROOT, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180

    def job_log() -> Path | None:  # eval/<job fingerprint>.jsonl: the job's episodes so far
        logs = list((out / "eval").glob("*.jsonl")) if (out / "eval").exists() else []
        return logs[0] if logs else None

    while time.time() < deadline and proc.poll() is None:
        if job_log() and job_log().read_text().count("\n") >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    text = job_log().read_text()
    before = [json.loads(line) for line in text.splitlines(keepends=True) if line.endswith("\n")]
    assert 2 <= len(before) < 6
    assert _cli("run", "--resume", str(out)) == 0
    after = _records(out)
    assert [r["seed"] for r in after] == list(range(6))
    assert after[: len(before)] == before  # kept as they were (wall times too), not rerun
    summary = json.loads((out / "summary.json").read_text())
    assert summary["results"][0]["episodes"] == 6


def test_a_run_folder_is_locked_while_in_use(tmp_path):
    from sgmp_bench.experiments.rundir import RunLock

    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
            import sys, time
            sys.path.insert(0, {str(ROOT)!r})
            from sgmp_bench.experiments.rundir import RunLock
            with RunLock({str(out)!r}):
                print("locked", flush=True)
                time.sleep(120)
        """),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(RunError, match=f"in use by process {holder.pid}"):
        with RunLock(out):
            pass
    holder.send_signal(signal.SIGKILL)  # a stale lock: its holder is dead
    holder.wait()
    with RunLock(out):
        assert (out / ".lock").read_text() == f"process {os.getpid()}"


def test_another_suites_folder_and_a_changed_trial_are_refused(tmp_path, capsys):
    from sgmp_bench.experiments.pipeline import all_trial_configs
    from sgmp_bench.experiments.rundir import check_out_dir
    from sgmp_bench.experiments.suite import load_suite

    out = tmp_path / "run"
    assert _cli("run", str(_suite(tmp_path)), "--out", str(out), "--set", "episodes=1") == 0
    other = tmp_path / "other.yaml"
    other.write_text(SUITE.replace("name: faults", "name: other"))
    assert _cli("run", str(other), "--out", str(out)) == 2
    assert "another suite's run ('faults', not 'other')" in capsys.readouterr().err
    # evaluation settings may change: the episodes are those of the new evaluation only
    assert _cli("run", "--resume", str(out), "--set", "episodes=2") == 0
    recs = _records(out)
    assert [r["seed"] for r in recs] == [0, 1] and len({r["job"] for r in recs}) == 1
    # a trial's configuration may not: checked before anything runs
    learning = tmp_path / "learning"
    learning.mkdir()
    (learning / "suite.yaml").write_text(
        SUITE.replace("[scripted]", "[hacman_pp]") + "train: {steps: 40, seeds: [0, 1]}\n"
    )
    stored = learning / "suite.yaml"
    # (more training steps: the trials are trained further)
    for ok in (["train.workers=2"], ["episodes=3"], ["train.seeds=[0, 1, 2]"], ["train.steps=600"]):
        check_out_dir(learning, load_suite(stored, ok), all_trial_configs)
    for change, diff in (
        (["train.random_steps=7"], "train.random_steps: 500 vs 7"),
        (["train.steps=20"], "train.steps: 40 vs 20"),
        (["train.steps=600", "train.eval_every=50"], "train.eval_every: 500 vs 50"),
    ):
        with pytest.raises(RunError, match=rf"trial hacman_pp/mujoco/\w+/seed0 .*{diff}"):
            check_out_dir(learning, load_suite(stored, change), all_trial_configs)


def test_unusable_output_folders_and_damaged_files_exit_2(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert _cli("run", str(_suite(tmp_path)), "--out", str(afile)) == 2
    assert "is a file" in capsys.readouterr().err
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    assert _cli("run", str(_suite(tmp_path)), "--out", str(stranger)) == 2
    assert "not a run folder" in capsys.readouterr().err
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "suite.yaml").write_text(SUITE)
    (rep / "summary.json").write_text("{bad")
    assert _cli("report", str(rep), "--no-gifs") == 2
    err = capsys.readouterr().err
    assert "summary.json: damaged" in err and "Traceback" not in err


def test_a_read_only_folder_exits_2(tmp_path, capsys, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.geteuid() == 0:  # root writes anyway: every write fails as on a read-only mount
        real = Path.write_text

        def denied(self, *a, **k):
            if str(self).startswith(str(ro)):
                raise OSError(errno.EROFS, "Read-only file system", str(self))
            return real(self, *a, **k)

        monkeypatch.setattr(Path, "write_text", denied)
    assert _cli("run", str(_suite(tmp_path)), "--out", str(ro / "run")) == 2
    err = capsys.readouterr().err
    assert "not writable" in err and "Traceback" not in err


# ---- the report ----------------------------------------------------------------------------
EVIL = 'v" onload="alert(3)" x="<script>alert(1)</script>|[x](javascript:alert(2))`'


def _hostile_run(tmp_path: Path) -> Path:
    """A run folder whose every free-text field carries EVIL (as hand-edited or older run
    folders can: the suite loader no longer lets it into names that become folders)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "suite.yaml").write_text(
        "name: hostile\n"
        f"description: {json.dumps(EVIL)}\n"
        f"tasks: [{{task: LiftCube-v0, label: {json.dumps(EVIL)}}}]\n"
        "backends: [mujoco]\npolicies: [scripted]\nepisodes: 2\n"
    )
    row = {
        "task": EVIL,
        "backend": "mujoco",
        "policy": "scripted",
        "train_backend": EVIL,
        "episodes": 2,
        "success_rate": 0.5,
        "success_ci95": [0.1, 0.9],
        "mean_return": -1.0,
    }
    machine = {"platform": EVIL, "cpu_count": EVIL, "python": EVIL, "packages": {EVIL: EVIL}}
    (run / "summary.json").write_text(json.dumps({"results": [row], "machine": machine}))
    recs = [
        {
            "task": EVIL,
            "backend": "mujoco",
            "policy": "scripted",
            "train_backend": EVIL,
            "variant": EVIL,
            "train_seed": 0,
            "seed": s,
            "success": bool(s),
            "split": EVIL,
            "category": EVIL,
            "return": -1.0,
            "steps": 3,
        }
        for s in range(2)
    ]
    (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    cell = {"success_rate": 0.5, "success_ci95": [0.1, 0.9]}
    transfer = {
        "matrix": {"scripted": {EVIL: {EVIL: {"mujoco": cell, EVIL: cell}}}},
        "gap": {"scripted": {EVIL: {EVIL: 0.1}}},
        "ranking": {
            EVIL: {
                "mean_kendall_tau": None,
                "mean_max_rank_violation": None,
                "order": {EVIL: [EVIL, "scripted"]},
                "order_text": {EVIL: EVIL},
            }
        },
        "budget": {
            "train_steps": EVIL,
            "seeds": [EVIL],
            "train_backends": [EVIL],
            "variants": [EVIL],
        },
        "cells": [],
        "machine": machine,
    }
    (run / "transfer.json").write_text(json.dumps(transfer))
    return run


def test_hostile_names_reach_the_report_as_text_only(tmp_path):
    from html.parser import HTMLParser

    from sgmp_bench.experiments.report import write_report

    page_path = write_report(_hostile_run(tmp_path), gifs=False)
    page = page_path.read_text()

    class Tags(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tags, self.attrs = set(), set()

        def handle_starttag(self, tag, attrs):
            self.tags.add(tag)
            self.attrs |= {name for name, _ in attrs}

    parser = Tags()
    parser.feed(page)
    allowed = {
        "html",
        "head",
        "meta",
        "title",
        "style",
        "body",
        "h1",
        "h2",
        "p",
        "b",
        "details",
        "summary",
        "pre",
        "table",
        "tr",
        "th",
        "td",
        "figure",
        "img",
        "figcaption",
    }
    assert parser.tags <= allowed, parser.tags - allowed
    assert parser.attrs <= {"charset", "class", "src", "alt"}, parser.attrs
    assert "<script" not in page.lower()
    assert page.count(html_escape(EVIL)) >= 5  # shown, as text, wherever it was
    md = page_path.with_suffix(".md").read_text()
    # outside code fences (shown verbatim: the resolved suite), nothing Markdown would render
    fence = re.search(r"^(`{3,})yaml$", md, re.M).group(1)
    prose = re.sub(rf"^{fence}yaml$.*?^{fence}$", "", md, flags=re.M | re.S)
    prose = "\n".join(line for line in prose.splitlines() if not line.startswith("!["))
    assert "<" not in prose  # no tag can open: every "<" arrives as &lt;
    assert not re.search(r"(?<!\\)\]\(", prose)  # and no link: "](" arrives escaped
    assert len(fence) > max(len(r) for r in re.findall("`+", EVIL))  # EVIL cannot close it
    for line in md.splitlines():  # every table row has as many cells as its header
        if line.startswith("| ") and EVIL[:1] in line:
            cells = [c for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            assert len(cells) in (7, 6, 4, 5), line


def html_escape(x: str) -> str:
    import html

    return html.escape(x, quote=True)


def test_sigterm_stops_a_parallel_training_run_and_its_workers(tmp_path):
    suite = _suite(
        tmp_path,
        "train: {steps: 100000, random_steps: 100000, checkpoint_every: 4, eval_every: 100000,"
        " seeds: [0, 1, 2], workers: 2, torch_threads: 1}\n",
    )
    suite.write_text(suite.read_text().replace("[scripted]", "[pdqn]"))
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sgmp_bench", "run", str(suite), "--out", str(out), "--quiet"],
        cwd=ROOT,
        start_new_session=True,  # its own process group: what is left of it can be counted
        stderr=subprocess.PIPE,
        text=True,
    )
    trials = [out / "train" / "pdqn" / "mujoco" / "suite" / f"seed{s}" for s in (0, 1)]
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if all((t / "checkpoints" / "latest").exists() for t in trials):
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read()
    assert time.time() < deadline, "the two trials did not checkpoint"
    os.kill(proc.pid, signal.SIGTERM)  # the main process only, as `kill PID` does
    rc = proc.wait(timeout=120)
    err = proc.stderr.read()
    assert rc == 130, err
    from sgmp_bench.cli import console

    assert f"continue with {console()} run --resume {out}" in err
    deadline = time.time() + 20
    while time.time() < deadline:  # the workers stop too (each after its checkpoint)
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        pytest.fail("worker processes outlived the run")
    for t in trials:
        assert (t / "checkpoints" / "latest").exists() and not (t / "done.json").exists()
    assert not (out / "train" / "pdqn" / "mujoco" / "suite" / "seed2").exists()  # not started


# ---- bad input: exit 2 and a message, before anything is simulated ----------------------------
BOMB = "name: bomb\na: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)

LEARNING = SUITE.replace("policies: [scripted]", "policies: [pdqn]")
DEEP = "[" * 900 + "]" * 900  # deeper than Python's recursion limit lets PyYAML compose
# the same in one --set value: a flow mapping of nested aliases
BOMB_SET = (
    "description={a: &a [x, x, x, x, x, x, x, x, x], "
    + ", ".join(
        f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]"
        for a, b in zip("abcdefgh", "bcdefghi", strict=True)
    )
    + "}"
)


@pytest.mark.parametrize(
    ("text", "sets", "message"),
    [
        (BOMB, [], "more than 100000 YAML nodes once aliases are expanded"),
        (b"\xe2\x28\xa1 not text", [], "not UTF-8 text"),
        (SUITE, ["episodes=[1,"], "the value is not valid YAML"),
        (SUITE + "episodes: 3\n", [], r"suite.yaml: line \d+: duplicate key 'episodes'"),
        (SUITE, ["seed=-1"], "'seed' must be >= 0"),
        (SUITE, ["train.seeds=[0, -3]"], r"'train.seeds\[1\]' must be >= 0"),
        (SUITE, ["episodes=1000000000"], "'episodes' must be <= 100000"),
        (SUITE, ["randomize.object_friction=[.nan, 1.0]"], "must be a finite number, got nan"),
        (SUITE, ["train.updates_per_step=0"], "'train.updates_per_step' must be >= 0.001"),
        (SUITE, ["train.random_steps=-5"], "'train.random_steps' must be >= 0"),
        (SUITE, ["train.workers=0"], "'train.workers' must be >= 1"),
        (SUITE, ["train.workers=100000"], "'train.workers' must be <= 1024"),
        (SUITE, ["backends=[mujoco, mujoco]"], "'backends' lists mujoco more than once"),
        (SUITE, ["name=../.."], "'name' is '../..'; it names a folder of the run"),
        (SUITE, ["observation.camera_size=100000"], "'observation.camera_size' must be <= 2048"),
        # values YAML can tag but not build, and keys that are not names
        (SUITE + "seed: !!int abc\n", [], r"line \d+: 'seed' is 'abc' tagged 'int'"),
        (SUITE + "executor: !!float abc\n", [], r"'executor' is 'abc' tagged 'float'"),
        (SUITE + "description: 2001-13-45\n", [], r"tagged 'timestamp'.*month must be"),
        (SUITE + "description: !custom x\n", [], r"tagged '!custom'"),
        (SUITE + "description: !foo x\n", [], r"'description' is 'x' tagged '!foo'"),
        (SUITE + "? [a, b]\n: 1\n", [], r"line \d+: a key must be a plain name, got a list"),
        (SUITE + "? {a: 1}\n: 2\n", [], r"line \d+: a key must be a plain name, got a mapping"),
        (SUITE + f"description: {DEEP}\n", [], "suite.yaml: lists or mappings nested too deeply"),
        (SUITE, [f"description={DEEP}"], "--set 'description=.*: lists or mappings nested too"),
        (SUITE, ["episodes=!!int abc"], r"--set 'episodes=!!int abc': .*tagged 'int'"),
        (SUITE, [BOMB_SET], "more than 100000 YAML nodes once aliases are expanded"),
        # what validate passed and run refused or mishandled later
        (LEARNING, ["train.seeds=[]"], "'train.seeds' is empty, so \\['pdqn'\\]"),
        (LEARNING, ["agent_options={pdqn: {choice_weight: 1.0}}"], "pdqn has no choice loss"),
        (SUITE, ["transfer.train_backends=[]"], "'transfer.train_backends' is empty"),
        (SUITE, ["transfer.object_splits=[a, a]"], "'transfer.object_splits' lists a more than"),
        (SUITE, ["transfer.episode_lengths=[3, 3]"], "lists 3 more than once"),
        (SUITE, ["transfer.object_splits=[unseen]"], "LiftCube-v0 refuses object='unseen'"),
        (SUITE, ["transfer.episode_lengths=[100000]"], "refuses episode_length=100000"),
    ],
    ids=lambda v: None,
)
def test_bad_input_exits_2_before_any_simulation(tmp_path, capsys, text, sets, message):
    path = tmp_path / "suite.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    args = [x for s in sets for x in ("--set", s)]
    t0 = time.perf_counter()
    assert _cli("run", str(path), "--out", str(tmp_path / "run"), *args) == 2
    assert time.perf_counter() - t0 < 30  # the alias bomb is refused, not expanded
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert "Traceback" not in err and not (tmp_path / "run").exists()


def test_cuda_on_a_machine_without_one_exits_2_before_training(tmp_path, capsys, monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    path = tmp_path / "suite.yaml"
    path.write_text(LEARNING)
    assert _cli("run", str(path), "--out", str(tmp_path / "run"), "--set", "train.device=cuda") == 2
    err = capsys.readouterr().err
    assert "'train.device' is cuda but this machine has no CUDA device" in err, err
    assert not (tmp_path / "run").exists()


def _scripted_faulty_at(monkeypatch, seed: int, fault):
    """Patch the scripted policy so that in the episode of `seed` each action is `fault(action)`
    (which may raise instead); returns the real `act`, to restore it."""
    from policies.scripted import ScriptedPolicy

    real_reset, real_act = ScriptedPolicy.reset, ScriptedPolicy.act

    def reset(self, seed=None):
        self.seed_now = seed
        real_reset(self, seed)

    def act(self, obs, env=None):
        action = real_act(self, obs, env)
        return fault(action) if self.seed_now == seed else action

    monkeypatch.setattr(ScriptedPolicy, "reset", reset)
    monkeypatch.setattr(ScriptedPolicy, "act", act)
    return real_act


def test_a_policy_that_raises_ends_the_run_with_exit_2_keeping_its_episodes(
    tmp_path, capsys, monkeypatch
):
    def bug(action):  # the episode of seed 2 raises at its first action
        raise ValueError("a bug in the policy")

    real_act = _scripted_faulty_at(monkeypatch, 2, bug)
    out = tmp_path / "run"
    assert _cli("run", str(_suite(tmp_path)), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "policy 'scripted' failed to act (episode seed 2, step 0): ValueError" in err
    assert "the episodes finished so far are kept" in err and "Traceback" not in err
    (log,) = (out / "eval").glob("*.jsonl")
    assert [json.loads(line)["seed"] for line in log.read_text().splitlines()] == [0, 1]
    from policies.scripted import ScriptedPolicy

    monkeypatch.setattr(ScriptedPolicy, "act", real_act)
    assert _cli("run", "--resume", str(out)) == 0  # fixed: only the rest is run
    assert [r["seed"] for r in _records(out)] == list(range(6))


def test_a_policy_that_calls_sys_exit_ends_the_run_with_exit_2_keeping_its_episodes(
    tmp_path, capsys, monkeypatch
):
    def leave(action):  # the episode of seed 2 calls sys.exit(0) at its first action
        raise SystemExit(0)

    _scripted_faulty_at(monkeypatch, 2, leave)
    out = tmp_path / "run"
    assert _cli("run", str(_suite(tmp_path)), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "policy 'scripted' called sys.exit(0) while acting (episode seed 2, step 0)" in err
    (log,) = (out / "eval").glob("*.jsonl")
    assert [json.loads(line)["seed"] for line in log.read_text().splitlines()] == [0, 1]


def test_a_malformed_action_is_the_policy_s_fault_exit_2_keeping_episodes(
    tmp_path, capsys, monkeypatch
):
    """A policy that returns a point id out of range or NaN parameters: not an engine fault
    (which would fail that episode and let the run exit 0 with a lower score) but the policy's,
    named with task, engine and seed; the episodes before it are kept."""
    _scripted_faulty_at(monkeypatch, 3, lambda action: {**action, "point": 1_000_000})
    out = tmp_path / "run"
    assert _cli("run", str(_suite(tmp_path)), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "policy 'scripted' gave a malformed action on LiftCube-v0/mujoco" in err, err
    assert "episode seed 3, step 0" in err and "point index 1000000" in err
    assert "Traceback" not in err
    (log,) = (out / "eval").glob("*.jsonl")
    assert [json.loads(line)["seed"] for line in log.read_text().splitlines()] == [0, 1, 2]


def test_an_env_that_cannot_be_built_ends_the_run_with_exit_2(tmp_path, capsys, monkeypatch):
    from sgmp_bench import env as env_mod

    def cannot(*a, **k):
        raise MemoryError("cannot allocate a 2048 x 2048 framebuffer")

    monkeypatch.setattr(env_mod, "SgmpEnv", cannot)
    assert _cli("run", str(_suite(tmp_path)), "--out", str(tmp_path / "run")) == 2
    err = capsys.readouterr().err
    assert "cannot build LiftCube-v0 on mujoco: MemoryError" in err
    assert "every episode would fail" in err and "Traceback" not in err


def test_a_run_folder_of_the_old_layout_is_not_silently_retrained(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "train" / "hacman_pp" / "seed0").mkdir(parents=True)
    (out / "suite.yaml").write_text(SUITE.replace("[scripted]", "[hacman_pp]"))
    assert _cli("run", "--resume", str(out)) == 2
    err = capsys.readouterr().err
    assert "written by an earlier version (train/hacman_pp/seed0)" in err
    assert "train/<agent>/mujoco/suite/seed<k>/" in err


# ---- worker processes ------------------------------------------------------------------------
def _kill_self(x: int) -> int:
    if x == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def _sleep_and_report(path: str, seconds: float) -> None:
    Path(path).write_text(str(os.getpid()))
    time.sleep(seconds)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")  # a zombie has died, whoever reaps it


def test_a_killed_worker_is_a_named_error_not_a_traceback():
    from sgmp_bench.experiments.executor import run_jobs

    with pytest.raises(RunError, match="a worker process died.*--resume"):
        run_jobs(_kill_self, [(0,), (1,), (2,)], "local", workers=2)


def test_workers_die_with_a_sigkilled_run(tmp_path):
    """SIGKILL of the process that runs the pool (no handler runs): its workers go too, within
    seconds, instead of training on beside a later --resume and outside the lock."""
    files = [tmp_path / "a", tmp_path / "b"]
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from sgmp_bench.experiments.executor import run_jobs
        from tests.test_faults import _sleep_and_report
        run_jobs(_sleep_and_report, [({str(files[0])!r}, 300), ({str(files[1])!r}, 300)],
                 "local", workers=2)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT)
    deadline = time.time() + 120
    while time.time() < deadline and not all(f.exists() and f.read_text() for f in files):
        time.sleep(0.1)
    pids = [int(f.read_text()) for f in files]
    assert all(_alive(p) for p in pids)
    proc.kill()
    proc.wait()
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids), "a worker outlived its SIGKILLed run"


# ---- a full disk while saving tensors or writing the report ----------------------------------
def test_a_full_disk_inside_torch_save_is_named_and_keeps_the_old_file(tmp_path, monkeypatch):
    """torch.save writes into /dev/full (the kernel's ENOSPC, not a simulated one): a RunError
    saying the disk is full, the previous agent.pt whole, no temporary left."""
    import builtins

    from sgmp_bench.experiments import rundir

    path = tmp_path / "agent.pt"
    rundir.save_tensors({"w": torch.ones(3)}, path)
    real_open = builtins.open

    def full_open(file, mode="r", *a, **k):
        return (
            real_open("/dev/full", mode, *a, **k) if "w" in mode else real_open(file, mode, *a, **k)
        )

    monkeypatch.setattr(rundir, "open", full_open, raising=False)
    with pytest.raises(RunError, match=r"agent\.pt: the disk is full"):
        rundir.save_tensors({"w": torch.zeros(100_000)}, path)
    monkeypatch.undo()
    assert torch.equal(torch.load(path, weights_only=True)["w"], torch.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["agent.pt"]


def test_a_full_disk_during_report_keeps_the_previous_report(tmp_path, monkeypatch):
    from sgmp_bench.experiments.report import write_report

    run = _hostile_run(tmp_path)
    page = write_report(run, gifs=False)
    before = {p.name: p.read_bytes() for p in page.parent.iterdir()}
    assert "report.html" in before and any(n.endswith(".png") for n in before)
    real_write_text = Path.write_text

    def half_then_full(self, text, *a, **k):  # half the page reaches the disk, then ENOSPC
        real_write_text(self, text[: len(text) // 2], *a, **k)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_text", half_then_full)
    with pytest.raises(RunError, match="disk is full"):
        write_report(run, gifs=False)
    monkeypatch.undo()
    after = {p.name: p.read_bytes() for p in page.parent.iterdir()}
    assert after["report.html"] == before["report.html"]
    assert not [n for n in after if n.endswith(".tmp")]


# ---- small input defects ---------------------------------------------------------------------
def test_an_exponent_without_a_dot_is_a_float(tmp_path):
    from sgmp_bench.experiments.suite import load_suite

    path = _suite(tmp_path, "train: {updates_per_step: 5e-1}\n")
    assert load_suite(path).train.updates_per_step == 0.5
    assert load_suite(path, ["train.updates_per_step=2E-1"]).train.updates_per_step == 0.2


def test_a_dangling_or_looping_link_as_out_is_named(tmp_path, capsys):
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    for out in ("dangling", "a"):
        assert _cli("run", str(_suite(tmp_path)), "--out", str(tmp_path / out)) == 2
        assert "is a symbolic link to" in capsys.readouterr().err


def test_resume_refuses_a_suite_other_than_the_folders(tmp_path, capsys):
    out = tmp_path / "run"
    assert _cli("run", str(_suite(tmp_path)), "--out", str(out), "--set", "episodes=1") == 0
    other = _suite(tmp_path, name="other.yaml", extra="description: changed\n")
    capsys.readouterr()
    assert _cli("run", str(other), "--resume", str(out)) == 2
    assert "is not the suite of the run" in capsys.readouterr().err
    assert _cli("run", str(_suite(tmp_path)), "--resume", str(out), "--set", "episodes=1") == 0


def test_report_critic_step_must_be_a_count(tmp_path, capsys):
    from sgmp_bench.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["report", str(tmp_path), "--critic-step", "-1"])
    assert exc.value.code == 2 and "integer >= 0" in capsys.readouterr().err


def test_engine_faults_are_shown_with_their_seeds_and_causes(tmp_path, capsys, monkeypatch):
    """An episode the engine fails counts as a failure and the run goes on; the terminal
    summary, summary.json and the report name its seed and cause."""
    from sgmp_bench import env as env_mod
    from sgmp_bench import penetration
    from sgmp_bench.backend import SimulationError

    real_reset, real_check = env_mod.SgmpEnv.reset, penetration.check
    state = {"seed": None}

    def reset(self, *, seed=None, options=None):
        state["seed"] = seed
        return real_reset(self, seed=seed, options=options)

    def check(backend, scene):
        if state["seed"] == 4 and getattr(backend, "_stepped", False):
            raise SimulationError("object 'object' is 9.9 mm inside 'table' (planted)")
        backend._stepped = True
        return real_check(backend, scene)

    monkeypatch.setattr(env_mod.SgmpEnv, "reset", reset)
    monkeypatch.setattr(env_mod.penetration, "check", check)
    out = tmp_path / "run"
    assert _cli("run", str(_suite(tmp_path)), "--out", str(out)) == 0
    text = capsys.readouterr().out
    assert "simulation error, episode seed 4: SimulationError: object 'object' is 9.9 mm" in text
    row = json.loads((out / "summary.json").read_text())["results"][0]
    assert row["errors"] == 1 and row["error_episodes"][0]["seed"] == 4
    monkeypatch.undo()
    from sgmp_bench.experiments.report import write_report

    page = write_report(out, gifs=False).read_text()
    assert "<h2>Simulation errors</h2>" in page and "9.9 mm inside" in page


@pytest.mark.parametrize(
    "name, content, why",
    [
        ("card.json", "[1, 2]", "a JSON list, not an object"),
        ("card.json", '{"agent": "hacman_pp"}', "no 'task'"),
        # the real card, changed
        ("card.json", lambda c: c.pop("steps"), "no 'steps'"),
        ("card.json", lambda c: c.pop("train_backend"), "no 'train_backend'"),
        ("card.json", lambda c: c["observation"].update(n_object_points="x"), "points' is 'x'"),
        ("card.json", lambda c: c.update(heldout=[]), "'heldout' is a JSON list, not an"),
        ("trial.json", '["config"]', "a JSON list, not an object"),
        ("trial.json", '{"fingerprint": "0", "config": {}}', "no 'config.agent'"),
        ("trial.json", b"\xff\xfe{}", "not UTF-8 text, byte 0"),
        ("done.json", '{"step": "many", "episodes": 3}', "'step' is 'many'"),
        ("done.json", '{"step": true, "episodes": 3}', "'step' is True"),
    ],
)
def test_damaged_but_readable_records_are_named(tmp_path, capsys, name, content, why):
    """Records that parse as JSON but are not what they should be: exit 2 naming the file and
    what is wrong, not a KeyError or TypeError traceback."""
    src = ROOT / "results" / "agents" / "doublebin-hacman_pp-seed0"
    folder = tmp_path / "agent"
    folder.mkdir()
    for f in ("agent.pt", "trial.json", "done.json"):
        (folder / f).write_bytes((src / f).read_bytes())
    if callable(content):
        card = json.loads((src / "card.json").read_text())
        content(card)
        content = json.dumps(card)
    # (without a card, it is read from trial.json and done.json)
    (folder / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    from sgmp_bench.cli import main

    assert main(["evaluate", str(folder), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{folder / name}: damaged" in err and why in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "read, what",
    [
        (lambda rundir, path: rundir.read_json(path, "run summary"), "run summary"),
        (lambda rundir, path: rundir.read_jsonl(path), "log"),
        (lambda rundir, path: rundir.read_csv(path, "learning curve", {}), "learning curve"),
    ],
    ids=["json", "jsonl", "csv"],
)
def test_an_oversized_record_is_refused_unread(tmp_path, monkeypatch, read, what):
    from sgmp_bench.experiments import rundir

    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"results": [0] * 1000}))
    monkeypatch.setattr(rundir, "MAX_JSON_BYTES", 100)
    with pytest.raises(RunError, match=rf"summary.json: damaged {what} \(\d+ bytes, more than a "):
        read(rundir, path)


# ---- damaged files of a run folder: named, with the fix, exit 2, no traceback ---------------
FAKE_RUN = """
name: damaged
task: LiftCube-v0
observation: {camera_size: 64, n_object_points: 32, n_background_points: 64}
backends: [fake]
policies: [pdqn]
episodes: 2
train: {backend: fake, steps: 12, random_steps: 6, eval_every: 6, eval_episodes: 1,
        checkpoint_every: 6, seeds: [0]}
agent_options: {pdqn: {batch_size: 8}}
"""
TRIAL = "train/pdqn/fake/suite/seed0"


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A finished run of one trained agent on the fake engine (each test damages a copy)."""
    folder = tmp_path_factory.mktemp("trained")
    (folder / "suite.yaml").write_text(FAKE_RUN)
    assert _cli("run", str(folder / "suite.yaml"), "--out", str(folder / "run")) == 0
    return folder / "run"


def _halve(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _prepend(line: bytes):
    return lambda path: path.write_bytes(line + path.read_bytes())


def _write(data: str | bytes):
    return lambda path: path.write_bytes(data if isinstance(data, bytes) else data.encode())


def _npz_claiming(path: Path, rows: int, width: int | None = None) -> None:
    """An .npz whose one member's header promises `rows` int16 rows (of `width` columns) and
    holds none."""
    import zipfile

    head = io.BytesIO()
    shape = (rows,) if width is None else (rows, width)
    np.lib.format.write_array_header_1_0(
        head, {"descr": "<i2", "fortran_order": False, "shape": shape}
    )
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("k.npy", head.getvalue())  # (the header starts with the magic)


NOT_UTF8 = bytes(range(128, 256))
PREPARE = {  # what makes --resume read the file again
    "retrain": lambda run: (run / TRIAL / "done.json").unlink(),  # from the last checkpoint
    "reevaluate": lambda run: [p.unlink() for p in (run / "eval").iterdir()],  # loads agent.pt
}
COMMANDS = {
    "resume": lambda run: ("run", "--resume", str(run)),
    "report": lambda run: ("report", str(run), "--no-gifs"),
    "evaluate": lambda run: ("evaluate", str(run / TRIAL), "--episodes", "1"),
}


@pytest.mark.parametrize(
    "prepare, victim, damage, command, message",
    [
        # training: the agent, the checkpoint, the trial's records
        ("reevaluate", f"{TRIAL}/agent.pt", _halve, "resume", r"agent\.pt is damaged \(Runtime"),
        (None, f"{TRIAL}/agent.pt", _halve, "evaluate", r"agent\.pt is damaged \(RuntimeError"),
        (
            "reevaluate",
            f"{TRIAL}/agent.pt",
            lambda p: torch.save({"weights": {}}, p),
            "resume",
            r"agent\.pt is damaged \(ValueError: not an agent's state .*delete .*seed0 to train",
        ),
        (
            "retrain",
            f"{TRIAL}/checkpoints/latest",
            _write(b"\x80\xfe\x00garbage"),
            "resume",
            r"latest: damaged checkpoint pointer .*; write step-0+12 into it to resume from",
        ),
        (
            "retrain",
            f"{TRIAL}/checkpoints/step-*/state.pt",
            lambda p: torch.save({"step": 12}, p),
            "resume",
            r"state\.pt is damaged \(ValueError: no 'agent'\); delete .*seed0 to train",
        ),
        (
            "retrain",
            f"{TRIAL}/checkpoints/step-*/state.pt",
            lambda p: os.truncate(p, 2**30 + 1),  # sparse: no gigabyte written
            "resume",
            r"state\.pt is damaged \(ValueError: 1073741825 bytes, more than a trial's state",
        ),
        (
            None,
            f"{TRIAL}/agent.pt",
            lambda p: os.truncate(p, 2**30 + 1),
            "evaluate",
            r"agent\.pt is damaged \(ValueError: 1073741825 bytes, more than a trained agent",
        ),
        (
            "retrain",
            f"{TRIAL}/checkpoints/step-*/buffer.npz",
            lambda p: _npz_claiming(p, 10**9),
            "resume",
            r"buffer\.npz is damaged \(ValueError: k\.npy: 1000000000 rows, more than \d+\)",
        ),
        (
            "retrain",
            f"{TRIAL}/checkpoints/step-*/buffer.npz",
            lambda p: _npz_claiming(p, 8, 12_500_000),  # few rows, each 25 MB wide
            "resume",
            r"buffer\.npz is damaged \(ValueError: k\.npy: rows of 25000000 bytes, more than",
        ),
        (
            "retrain",
            f"{TRIAL}/checkpoints/step-*/buffer.npz",
            lambda p: np.savez(p.open("wb"), k=np.array([{}], object)),
            "resume",
            r"buffer\.npz is damaged \(ValueError: k\.npy: holds Python objects",
        ),
        (None, f"{TRIAL}/trial.json", _write("[1, 2]"), "resume", "a JSON list, not an object"),
        ("retrain", f"{TRIAL}/train_episodes.jsonl", _prepend(b"5\n"), "resume", ":1: damaged"),
        ("retrain", f"{TRIAL}/curve.csv", _write(NOT_UTF8), "resume", "not UTF-8 text, byte 0"),
        (None, f"{TRIAL}/curve.csv", _write(NOT_UTF8), "resume", "damaged learning curve"),
        (None, f"{TRIAL}/curve.csv", _write("a,b\n1,2\n"), "resume", "no column 'step'"),
        (None, f"{TRIAL}/curve.csv", _write("step,episodes\nx,1\n"), "resume", "no column 'succ"),
        # evaluation logs
        (None, "eval/*.jsonl", _prepend(b"5\n"), "resume", r":1: damaged record \(a JSON number"),
        (None, "eval/*.jsonl", _prepend(b'{"seed": 1}\n'), "resume", r":1: .*\(no 'policy'\)"),
        (
            None,
            "eval/*.jsonl",
            lambda p: p.write_bytes(p.read_bytes() + b"\xff\n"),
            "resume",
            "UTF",
        ),
        # what the report reads
        (None, "summary.json", _write("[1]"), "report", r"damaged run summary \(a JSON list"),
        (None, "summary.json", _write('{"results": [{"task": "x"}]}'), "report", "results\\[0\\]"),
        (None, "summary.json", _write('{"results": [], "machine": 3}'), "report", "'machine' is 3"),
        (None, "episodes.jsonl", _prepend(b"5\n"), "report", r":1: damaged record .* report again"),
        (None, "episodes.jsonl", _prepend(NOT_UTF8 + b"\n"), "report", r"\(not UTF-8 text\)"),
        (
            None,
            "learning_curves.csv",
            _write(NOT_UTF8),
            "report",
            "rewrite it with `sgmp-bench run",
        ),
        (None, "learning_curves.csv", _write(""), "report", r"curves \(no column 'agent'\)"),
        (
            None,
            "transfer.json",
            _write('{"matrix": {"pdqn": 1}, "gap": {}, "ranking": {}}'),
            "report",
            r"transfer summary \('matrix.pdqn' is a JSON number",
        ),
    ],
    ids=lambda v: None,
)
def test_a_damaged_run_folder_file_is_named(
    trained_run, tmp_path, capsys, prepare, victim, damage, command, message
):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(trained_run, run)
    if prepare:
        PREPARE[prepare](run)
    path = next(run.glob(victim)) if "*" in victim else run / victim
    damage(path)
    capsys.readouterr()
    assert _cli(*COMMANDS[command](run)) == 2
    err = capsys.readouterr().err
    assert str(path) in err and re.search(message, err), err
    assert "Traceback" not in err


def _two_gigabytes() -> None:  # a reader without a bound fails here, not by filling the machine
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (2**31, 2**31))


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "/dev/zero is not a regular file; a suite is a YAML text file"),
        (bytes(range(256)), "not UTF-8 text (byte 128)"),
        (b"name: x\x00\n", "unacceptable character #x0000"),
    ],
    ids=["/dev/zero", "binary", "NUL"],
)
def test_validate_refuses_what_is_no_suite_without_reading_it_all(tmp_path, content, message):
    path = Path("/dev/zero") if content is None else tmp_path / "suite.yaml"
    if content is not None:
        path.write_bytes(content)
    proc = subprocess.run(
        [sys.executable, "-m", "sgmp_bench", "validate", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_two_gigabytes,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_report_of_a_cut_episode_log_names_what_is_missing(tmp_path, capsys):
    """episodes.jsonl cut short (here: the random policy's episodes gone) is not reported as
    the whole run: the counts summary.json gives are checked, and the fix named."""
    from sgmp_bench.cli import main

    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                str(ROOT / "suites" / "smoke.yaml"),
                "--out",
                str(out),
                "--quiet",
                "--set",
                "backends=[fake]",
            ]
        )
        == 0
    )
    path = out / "episodes.jsonl"
    lines = path.read_text().splitlines()
    path.write_text("".join(x + "\n" for x in lines if '"policy": "random"' not in x))
    assert main(["report", str(out), "--no-gifs"]) == 2
    err = capsys.readouterr().err
    assert (
        "holds 2 episodes where summary.json counts 4 (random on DoubleBin-v0/fake: 0 of 2" in err
    )
    assert f"sgmp-bench run --resume {out}" in err


def test_a_report_of_an_unfinished_run_says_it_has_not_finished(tmp_path, capsys):
    from sgmp_bench.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "suite.yaml").write_text((ROOT / "suites" / "smoke.yaml").read_text())
    assert main(["report", str(run)]) == 2
    assert "has no summary.json: the run has not finished" in capsys.readouterr().err
    assert not (run / "report").exists()
