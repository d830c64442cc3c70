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
- Reading (`read_json`, `read_jsonl`, `read_csv`): at most MAX_JSON_BYTES, as UTF-8, each record
  checked against its schema (TRIAL, DONE, EPISODE, CURVE, SUMMARY, ...); `read_jsonl` drops a
  torn last line (a SIGKILL while writing) and rewrites the log without it.

Every failure here is a `RunError` naming the file and what to do; the command line prints it and
exits 2.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import hashlib
import io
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


MAX_JSON_BYTES = 256 * 2**20  # a run's records, logs and curves are kilobytes to megabytes
# agent.pt and state.pt: networks, optimiser moments and RNG states (2.5-4 MB for the `cpu`
# networks, ~40 MB for `paper`); read whole by torch.load, so refused unread above this
MAX_TENSOR_FILE_BYTES = 2**30
REWRITTEN = "restore it, or delete it to have it rewritten"
NUMBER = (int, float)
OPTIONAL_STR = (str, type(None))
# The schemas of what a run folder holds, checked wherever it is read (`schema_problem`).
TRIAL = {"fingerprint": str, "config": dict}  # train/.../trial.json
DONE = {"step": int, "episodes": int}  # train/.../done.json
# demos/<key>/demos.json and a trial's demos.json: what the oracle's episodes gave
DEMOS = {"episodes": int, "successful": int, "transitions": int, "primitives?": dict}
TRAIN_EPISODE = {"episode": int}  # a line of train/.../train_episodes.jsonl
# a line of eval/<job>.jsonl and of episodes.jsonl (what aggregate and the report use)
EPISODE = {
    "policy": str,
    "backend": str,
    "seed": int,
    "success": bool,
    "return": NUMBER,
    "steps": int,
}
CURVE = {  # train/.../curve.csv
    "step": int,
    "episodes": int,
    "success_rate": float,
    "ci_lo": float,
    "ci_hi": float,
    "mean_return": float,
    "wall_s": float,
}
CURVE_FIX = "restore it, or delete it (losing the trial's learning curve so far)"
LEARNING_CURVES = {"agent": str, "step": int, "success_rate": float, "mean_return": float}
RESULT = {  # a row of summary.json's results
    "task": OPTIONAL_STR,
    "backend": str,
    "policy": str,
    "train_backend": OPTIONAL_STR,
    "success_rate": NUMBER,
    "success_ci95": [NUMBER],
    "episodes": int,
    "mean_return": NUMBER,
}
SUMMARY = {"results": [RESULT], "machine?": dict}
_CELL = {"success_rate": NUMBER, "success_ci95": [NUMBER]}
TRANSFER = {  # transfer.json, as far as the report reads it
    "machine?": dict,
    "budget?": dict,
    "matrix": {str: {str: {str: {str: _CELL}}}},  # policy -> variant -> train -> eval backend
    "gap": {str: {str: {str: NUMBER}}},
    "ranking": {
        str: {
            "mean_kendall_tau": (*NUMBER, type(None)),
            "mean_max_rank_violation": (*NUMBER, type(None)),
            "order": {str: [str]},
            "order_text?": {str: str},
        }
    },
    "cells?": [
        {
            "policy": str,
            "eval_backend": str,
            "split": OPTIONAL_STR,
            "train_backend": OPTIONAL_STR,
            "variant": OPTIONAL_STR,
            "success_at?": {str: {"success_rate": NUMBER}},
        }
    ],
}


def _kind(value: Any) -> str:
    names = {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null"}
    return names.get(type(value), "number")


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def schema_problem(value: Any, schema: Any, at: str = "") -> str | None:
    """What keeps JSON `value` from matching `schema`, None when nothing does. A schema is a dict
    of keys and their schemas (an object holding those keys; a key ending in "?" may be absent),
    {str: schema} (an object whose every value matches it), [schema] (a list whose every item
    matches it), or a type or tuple of types (type(None) allows null; a boolean is no number)."""
    if isinstance(schema, dict):
        if not isinstance(value, dict):
            return f"{f'{at!r} is ' if at else ''}a JSON {_kind(value)}, not an object"
        if list(schema) == [str]:
            checks = [(k, schema[str]) for k in value]
        else:
            checks = [
                (k.removesuffix("?"), sub)
                for k, sub in schema.items()
                if not k.endswith("?") or k[:-1] in value
            ]
        for key, sub in checks:
            where = f"{at}.{key}" if at else key
            if key not in value:
                return f"no {where!r}"
            if why := schema_problem(value[key], sub, where):
                return why
        return None
    if isinstance(schema, list):
        if not isinstance(value, list):
            return f"{at!r} is {_shown(value)}, not a list"
        for i, item in enumerate(value):
            if why := schema_problem(item, schema[0], f"{at}[{i}]"):
                return why
        return None
    types = schema if isinstance(schema, tuple) else (schema,)
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        return f"{at!r} is {_shown(value)}"
    return None


def damaged(path: Path, what: str, why: str, fix: str = REWRITTEN) -> RunError:
    return RunError(f"{path}: damaged {what} ({why}); {fix}")


def read_bytes(
    path: Path, what: str = "file", fix: str = REWRITTEN, limit: int | None = None
) -> bytes:
    """The bytes of a file of a run folder, at most `limit` (MAX_JSON_BYTES): a larger file is
    refused unread, and what never ends (/dev/zero, a pipe) is refused after that many."""
    path, limit = Path(path), limit or MAX_JSON_BYTES
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            data = b"" if size > limit else f.read(limit + 1)
    except OSError as exc:
        raise _os_error(exc, path, "read") from None
    if size > limit or len(data) > limit:
        too_big = f"{size} bytes" if size > limit else f"over {limit} bytes"
        raise damaged(path, what, f"{too_big}, more than a {what} can be", fix)
    return data


def check_size(path: Path, what: str, limit: int) -> None:
    """ValueError when the file at `path` is larger than `limit` bytes (before it is read)."""
    size = Path(path).stat().st_size
    if size > limit:
        raise ValueError(f"{size} bytes, more than a {what} can be ({limit})")


MAX_ROW_BYTES = 1 << 20  # one stored transition's widest array: a few KB at the paper's sizes


def check_npz(path: Path, max_rows: int, max_row_bytes: int = MAX_ROW_BYTES) -> None:
    """ValueError naming the first problem of an .npz archive of arrays, from the members'
    headers alone (before any array is read): a member that is not a plain .npy array (a
    pickled object array, another file), one of more than `max_rows` rows (a replay buffer
    holds at most its capacity) or rows wider than `max_row_bytes`, or one whose header
    promises more bytes than it holds. The memory a load takes is then bounded by `max_rows`
    rows of at most `max_row_bytes` each, per member."""
    import zipfile

    import numpy as np

    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            name = info.filename
            if not name.endswith(".npy"):
                raise ValueError(f"unexpected member {name!r}")
            with z.open(info) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    raise ValueError(f"{name}: .npy format {version}")
                header = f.tell()
            if dtype.hasobject:
                raise ValueError(f"{name}: holds Python objects")
            if shape and shape[0] > max_rows:
                raise ValueError(f"{name}: {shape[0]} rows, more than {max_rows}")
            row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize if shape else 0
            if row > max_row_bytes:
                raise ValueError(f"{name}: rows of {row} bytes, more than {max_row_bytes}")
            need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            if info.file_size - header < need:
                raise ValueError(f"{name}: {info.file_size - header} bytes for a {shape} array")


def read_text(path: Path, what: str = "file", fix: str = REWRITTEN) -> str:
    """`read_bytes`, as UTF-8 text."""
    try:
        return read_bytes(path, what, fix).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise damaged(path, what, f"not UTF-8 text, byte {exc.start}", fix) from None


def read_json(path: Path, what: str = "file", fields: Any = None, fix: str = REWRITTEN) -> Any:
    """A JSON file of a run folder, or a RunError naming it when it is damaged: not JSON, larger
    than MAX_JSON_BYTES, or, with `fields`, not matching that schema (`schema_problem`)."""
    text = read_text(path, what, fix)
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, an int of 5000 digits, [[[[
        raise damaged(path, what, str(exc) or "nested too deeply", fix) from None
    if fields is not None and (why := schema_problem(data, fields)):
        raise damaged(path, what, why, fix)
    return data


def read_csv(
    path: Path, what: str, columns: dict[str, type], fix: str = REWRITTEN
) -> list[dict[str, Any]]:
    """The rows of a CSV file of a run folder whose header names `columns` (others are left
    out), each value converted to its column's type (int, float or str); a RunError naming the
    file and line of the first problem."""
    reader = csv.DictReader(io.StringIO(read_text(path, what, fix)))
    rows = []
    try:
        missing = [c for c in columns if c not in (reader.fieldnames or ())]
        if missing:
            raise damaged(path, what, f"no column {missing[0]!r}", fix)
        for row in reader:
            out = {}
            for col, tp in columns.items():
                value = row[col]
                try:
                    if value is None:
                        raise ValueError
                    out[col] = int(float(value)) if tp is int else tp(value)
                except (ValueError, OverflowError):
                    why = f"line {reader.line_num}: {col!r} is {_shown(value)}"
                    raise damaged(path, what, why, fix) from None
            rows.append(out)
    except csv.Error as exc:  # a NUL byte, an unterminated quote, a huge field
        raise damaged(path, what, f"line {reader.line_num}: {exc}", fix) from None
    return rows


def read_curve(path: Path) -> list[dict[str, Any]]:
    """A trial's learning curve (curve.csv), its rows typed as CURVE says."""
    return read_csv(path, "learning curve", CURVE, CURVE_FIX)


def read_jsonl(
    path: Path,
    fields: Any = None,
    keep: Callable[[dict], bool] | None = None,
    rewrite: bool = True,
    fix: str = "delete the line (or the file, to redo its work)",
) -> list[dict[str, Any]]:
    """The records of an append-only JSON-lines log (none when it does not exist), each an
    object matching the schema `fields`. A torn last line (the writer was killed mid-line: no
    newline ends it) is dropped; with `keep`, so is every record it rejects; the file is
    rewritten atomically (unless not `rewrite`) when anything was dropped. Any other damaged
    line is a RunError naming it: that is not what an interruption leaves."""
    path = Path(path)
    if not path.exists():
        return []
    lines = read_bytes(path, "log", "delete it, to redo its work").splitlines(keepends=True)
    records, dropped = [], False
    for n, line in enumerate(lines, 1):
        torn = n == len(lines) and not line.endswith(b"\n")
        dropped |= torn  # kept when whole, but rewritten with its newline
        if not line.strip():
            continue
        try:
            rec = json.loads(line.decode("utf-8"))
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError, ...
            if torn:
                continue
            why = "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else "not JSON"
            raise RunError(f"{path}:{n}: damaged record ({why}); {fix}") from None
        if why := schema_problem(rec, fields or {}):
            raise RunError(f"{path}:{n}: damaged record ({why}); {fix}")
        if keep is not None and not keep(rec):
            dropped = True
            continue
        records.append(rec)
    if dropped and rewrite:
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
