"""The run folder: what makes it safe to interrupt, resume and rerun.

- `RunLock`: one process at a time per run folder (an flock on `.lock`, released by the kernel
  when the holder dies, so a stale lock from a killed run is simply taken over).
- Fingerprints: a SHA-256 of a job's resolved configuration (`fingerprint`). A training trial
  stores it in `trial.json`, every episode record carries its evaluation job's; finished work is
  reused only when its fingerprint matches what the suite asks for now.
- `check_out_dir`: a folder written by another suite (or by this one with other settings) is
  refused, and so is a path that is a file.
- Atomic writes (`write_json_atomic`, `write_text_atomic`): a temporary file in the same folder,
  flushed to disk, then renamed over the target; a full disk leaves the old file whole.
- `read_jsonl`: the records of an append-only log, without a torn last line (a SIGKILL while
  writing), and the log rewritten without it.

Every failure here is a `RunError` naming the file and what to do; the command line prints it and
exits 2.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

# suite keys that say how a run is executed, not what it computes: changing them on --resume
# (more workers on a bigger machine) is allowed
EXECUTION_KEYS = ("executor", "train.workers", "transfer.eval_workers")


class RunError(RuntimeError):
    """A run cannot go on (a locked, foreign or damaged run folder, a full disk, a fault that
    would fail every episode). The message names the problem and the fix; exit status 2."""


def fingerprint(config: Any) -> str:
    """SHA-256 (hex, first 16 digits) of a JSON-serialisable configuration, key order ignored."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def without_execution_keys(suite_dict: dict[str, Any]) -> dict[str, Any]:
    """A suite's resolved dict minus `EXECUTION_KEYS` (for comparing two suites' results)."""
    out = json.loads(json.dumps(suite_dict, default=str))
    for key in EXECUTION_KEYS:
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.get(p, {})
        node.pop(parts[-1], None)
    return out


def describe_difference(a: Any, b: Any, path: str = "") -> str:
    """The first key path where two JSON-like values differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            sub = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                return f"{sub}: {a.get(k, '(absent)')!r} vs {b.get(k, '(absent)')!r}"
            if a[k] != b[k]:
                return describe_difference(a[k], b[k], sub)
    return f"{path or '(top)'}: {a!r} vs {b!r}"


def _os_error(exc: OSError, path: Path, doing: str) -> RunError:
    if exc.errno == errno.ENOSPC:
        fix = "the disk is full: free space, then resume with --resume"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        fix = "the folder is not writable: choose another --out, or fix its permissions"
    else:
        fix = exc.strerror or str(exc)
    return RunError(f"cannot {doing} {path}: {fix}")


def guarded_write(path: Path, write: Callable[[Path], None], doing: str = "write") -> None:
    """Atomic write: `write(tmp)` fills a temporary file beside `path`, which is flushed to disk
    and renamed over `path`. On failure the temporary is removed, `path` is left as it was and a
    RunError names the file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _os_error(exc, path, doing) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_tensors(obj: Any, path: Path) -> None:
    """torch.save of tensors and plain containers, atomically. Through a Python file object: a
    full disk is then the OSError (ENOSPC) that guarded_write names, where torch's own file
    writer raises a RuntimeError that says nothing of the disk."""
    import torch

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            torch.save(obj, f)

    guarded_write(path, write)


def write_text_atomic(path: Path, text: str) -> None:
    guarded_write(path, lambda tmp: tmp.write_text(text))


def write_json_atomic(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


MAX_JSON_BYTES = 256 * 2**20  # a run's records are kilobytes to megabytes
# the keys (and types) of the records a run folder holds, checked wherever they are read
TRIAL = {"fingerprint": str, "config": dict}  # train/.../trial.json
DONE = {"step": int, "episodes": int}  # train/.../done.json


def read_json(
    path: Path, what: str = "file", fields: dict[str, type | tuple[type, ...]] | None = None
) -> Any:
    """A JSON file of a run folder, or a RunError naming it when it is damaged: not JSON, larger
    than MAX_JSON_BYTES, or, with `fields`, not an object holding those keys with those types
    (None allowed where the type tuple names it)."""
    path = Path(path)

    def damaged(why: str) -> RunError:
        return RunError(
            f"{path}: damaged {what} ({why}); restore it, or delete it to have it rewritten"
        )

    try:
        if path.stat().st_size > MAX_JSON_BYTES:
            raise damaged(f"{path.stat().st_size} bytes, more than a {what} can be")
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise damaged(str(exc)) from None
    except OSError as exc:
        raise _os_error(exc, path, "read") from None
    if fields is not None:
        if not isinstance(data, dict):
            raise damaged(f"a JSON {type(data).__name__}, not an object")
        for key, tp in fields.items():
            if key not in data:
                raise damaged(f"no {key!r}")
            value = data[key]
            if isinstance(value, bool) and tp in (int, float, (int, float)):
                raise damaged(f"{key!r} is {value!r}")
            if not isinstance(value, tp):
                raise damaged(f"{key!r} is {value!r}")
    return data


def read_jsonl(path: Path, keep: Callable[[dict], bool] | None = None) -> list[dict[str, Any]]:
    """The records of an append-only JSON-lines log (none when it does not exist). A torn last
    line (the writer was killed mid-line) is dropped; with `keep`, so is every record it
    rejects; the file is rewritten atomically when anything was dropped. A damaged line before
    the last is a RunError: that is not what an interruption leaves."""
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_text().splitlines(keepends=True)
    records, dropped = [], False
    for n, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if n == len(lines):
                dropped = True  # torn by an interruption
                continue
            raise RunError(
                f"{path}:{n}: damaged record; delete the line (or the file, to redo its work)"
            ) from None
        if keep is not None and not keep(rec):
            dropped = True
            continue
        records.append(rec)
    if dropped:
        write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in records))
    return records


def append_jsonl(f, records: Iterable[dict[str, Any]]) -> None:
    """Append whole lines and push them to the disk (an open text file in append mode)."""
    for rec in records:
        f.write(json.dumps(rec) + "\n")
    f.flush()
    os.fsync(f.fileno())


class RunLock:
    """An exclusive lock on a run folder while a command writes to it (context manager)."""

    def __init__(self, folder: Path):
        self.path = Path(folder) / ".lock"
        self._f = None

    def __enter__(self) -> RunLock:
        try:
            self._f = open(self.path, "a+")
        except OSError as exc:
            raise _os_error(exc, self.path, "create the lock") from None
        try:
            fcntl.flock(self._f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._f.seek(0)
            holder = self._f.read().strip() or "another process"
            self._f.close()
            raise RunError(
                f"{self.path.parent} is in use by {holder}; wait for it to finish, or stop it "
                "(its checkpoints are kept) and resume"
            ) from None
        self._f.seek(0)
        self._f.truncate()
        self._f.write(f"process {os.getpid()}")
        self._f.flush()
        return self

    def __exit__(self, *exc) -> None:
        if self._f is not None:
            fcntl.flock(self._f.fileno(), fcntl.LOCK_UN)
            self._f.close()


def check_out_dir(out: Path, suite, trial_configs: Callable[[Any], dict[str, Any]]) -> None:
    """Refuse an output folder this run must not write into: a file; a folder with files but no
    suite.yaml; another suite's run (another name); or a run whose training trials were
    configured otherwise (`trial_configs(suite)` -> {trial key: configuration}; a trial both
    suites have must have the same configuration). What evaluation changes is allowed: the
    trained trials are reused and episodes of other evaluation jobs are not
    (pipeline.run_experiment)."""
    from sgmp_bench.experiments.suite import SuiteError, load_suite

    out = Path(out)
    if out.is_symlink() and not out.exists():  # dangling, or a loop of links
        try:
            target = os.readlink(out)
        except OSError:
            target = "?"
        raise RunError(
            f"--out {out} is a symbolic link to {target}, which does not exist (or is a loop "
            "of links); point it at a folder, or give another --out"
        )
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} is a file; give a folder (it is created if missing)")
    stored = out / "suite.yaml"
    if not stored.exists():
        if out.exists() and any(p.name != ".lock" for p in out.iterdir()):
            raise RunError(
                f"{out} holds files but no suite.yaml: it is not a run folder of sgmp-bench; "
                "give an empty or new folder"
            )
        return
    try:
        before = load_suite(stored)
    except SuiteError as exc:
        raise RunError(
            f"{stored} cannot be read back ({exc}); this folder cannot be reused"
        ) from None
    if before.name != suite.name:
        raise RunError(
            f"{out} holds another suite's run ({before.name!r}, not {suite.name!r}); give "
            "another --out"
        )
    old, new = trial_configs(before), trial_configs(suite)
    for key in sorted(set(old) & set(new)):
        if fingerprint(old[key]) != fingerprint(new[key]) and not trains_further(
            old[key], new[key]
        ):
            raise RunError(
                f"{out} holds trial {key} trained with another configuration "
                f"({describe_difference(old[key], new[key])}); start a new run with another "
                "--out (evaluation settings, and execution keys such as train.workers, may "
                "change, and train.steps may grow: the trials are then trained further)"
            )


def trains_further(old: dict[str, Any], new: dict[str, Any]) -> bool:
    """Whether trial configuration `new` is `old` with more training steps and nothing else
    changed: a finished or interrupted trial is then trained on from its last checkpoint."""
    if not (isinstance(old, dict) and isinstance(new, dict)):
        return False
    a, b = json.loads(json.dumps(old)), json.loads(json.dumps(new))
    sa, sb = a.get("train", {}).pop("steps", None), b.get("train", {}).pop("steps", None)
    return a == b and isinstance(sa, int) and isinstance(sb, int) and sb > sa
