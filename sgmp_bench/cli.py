"""Command line: `sgmp-bench COMMAND ...` (the console script; `python -m sgmp_bench` is the same).

Commands: `run` (a suite: train its agents, evaluate its policies on its backends), `transfer`
(train on each training backend, score on every backend), `report` (HTML + Markdown of a run
folder), `validate` (check a suite and print it resolved), `parity` (the cross-backend parity
report), `evaluate` (score a trained agent) and `list` (the registered backends, tasks and
policies; `list agents`: the committed trained agents). Bad input exits 2 with a message.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from sgmp_bench import registry
from sgmp_bench.experiments.pipeline import all_trial_configs
from sgmp_bench.experiments.rundir import RunError, RunLock, check_out_dir
from sgmp_bench.experiments.suite import SuiteError, SuiteWarning, load_suite


def console(script: str = "sgmp-bench") -> str:
    """How to call one of this environment's console scripts so that it works as printed: its
    bare name when that is what the shell finds (the venv activated), else its path in the
    environment's bin folder (a `make` user's .venv is not on PATH)."""
    here = Path(sys.executable).parent / script
    found = shutil.which(script)
    if found and (not here.exists() or Path(found).resolve() == here.resolve()):
        return script
    if here.exists():
        return shlex.quote(str(here))
    return f"{shlex.quote(sys.executable)} -m sgmp_bench" if script == "sgmp-bench" else script


def _resolve(args, command: str):
    """The suite (from a file, or the run folder's on --resume) and its checked output folder."""
    from sgmp_bench.experiments.pipeline import default_out_dir

    if args.resume:
        out = Path(args.resume)
        if not (out / "suite.yaml").exists():
            raise SuiteError(
                f"--resume {out}: no suite.yaml there; give a run folder of `{command}`"
            )
        suite = load_suite(out / "suite.yaml", args.set)
        if args.suite is not None:  # both given: they must describe the same run
            from sgmp_bench.experiments.rundir import describe_difference, without_execution_keys

            given = without_execution_keys(load_suite(args.suite, args.set).to_dict())
            stored = without_execution_keys(suite.to_dict())
            if given != stored:
                raise SuiteError(
                    f"{args.suite} is not the suite of the run in {out} "
                    f"({describe_difference(stored, given)}); resume with --resume {out} alone, "
                    "or run the suite into another --out"
                )
    elif args.suite is None:
        raise SuiteError("give a suite file, or --resume RUN_DIR")
    else:
        suite = load_suite(args.suite, args.set)
        out = Path(args.out) if args.out else default_out_dir(suite)
    check_out_dir(out, suite, all_trial_configs)
    return suite, out


def _experiment(suite, out: Path, args, transfer: bool) -> tuple[dict, float]:
    """The pipeline in the locked output folder; returns the summary and the wall time."""
    from sgmp_bench.experiments.pipeline import run_experiment

    command = "transfer" if transfer else "run"
    print(f"sgmp_bench: {command} suite {suite.name!r} -> {out}", file=sys.stderr)
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    with RunLock(out):
        summary = run_experiment(suite, out, transfer=transfer, progress=not args.quiet)
    return summary, time.perf_counter() - t0


def _anywhere(path) -> str:
    """A folder as a printed next command names it: absolute, so that the command works from
    any directory (the program is printed as a path too when it is not on PATH)."""
    return shlex.quote(str(Path(path).resolve()))


def _interrupted(command: str, out) -> int:
    print(
        f"interrupted; checkpoints and finished episodes are kept: continue with "
        f"{console()} {command} --resume {_anywhere(out)}",
        file=sys.stderr,
    )
    return 130


def _cmd_run(args) -> int:
    from sgmp_bench.experiments.pipeline import print_summary

    suite, out = _resolve(args, "run")
    try:
        summary, wall = _experiment(suite, out, args, transfer=False)
    except KeyboardInterrupt:
        return _interrupted("run", out)
    print_summary(summary)
    print(f"wrote {out / 'summary.json'} (total wall time {wall:.0f} s)")
    print(f"next: {console()} report {_anywhere(out)}")
    if (out / "train").exists():
        print(f"      {console('tensorboard')} --logdir {_anywhere(out / 'train')}")
    return 0


def _cmd_transfer(args) -> int:
    suite, out = _resolve(args, "transfer")
    try:
        summary, _ = _experiment(suite, out, args, transfer=True)
    except KeyboardInterrupt:
        return _interrupted("transfer", out)
    for pol, by_v in summary["transfer"]["matrix"].items():
        for v, by_tb in by_v.items():
            for tb, row in by_tb.items():
                cells = "  ".join(
                    f"{be} {c['success_rate']:.2f} [{c['success_ci95'][0]:.2f}, "
                    f"{c['success_ci95'][1]:.2f}]"
                    for be, c in row.items()
                )
                print(f"{pol:13s} {v:10s} train {tb:9s} -> {cells}")
    print(f"wrote {out / 'transfer.json'}")
    print(f"next: {console()} report {_anywhere(out)}")
    return 0


def _cmd_report(args) -> int:
    from sgmp_bench.experiments.report import write_report

    path = write_report(Path(args.run_dir), critic_step=args.critic_step, gifs=not args.no_gifs)
    print(f"wrote {path} and {path.with_suffix('.md')}")
    return 0


def _cmd_validate(args) -> int:
    suite = load_suite(args.suite, args.set)
    print(json.dumps(suite.to_dict(), indent=2))
    return 0


def _cmd_schema(args) -> int:
    from sgmp_bench.experiments.suite import suite_schema

    text = json.dumps(suite_schema(), indent=1) + "\n"
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(text, end="")
    return 0


def _cmd_parity(args) -> int:
    from sgmp_bench.experiments.evaluation import machine_info
    from sgmp_bench.experiments.parity import measure, write_report

    for b in args.backends:
        registry.resolve("backend", b)  # fail early, naming the package, before measuring
    rows = []
    for b in args.backends:
        print(f"measuring {b} ...", file=sys.stderr)
        rows.append(measure(b, grasp_tries=args.grasp_tries))
    out = Path(args.out)
    write_report(rows, out, machine_info())
    print((out / "parity.md").read_text())
    return 0


def _cmd_list(args) -> int:
    if args.what == "agents":
        from sgmp_bench.trained import AGENTS_DIR, list_agents

        found = list_agents()
        if not found:
            print(f"no trained agents in {AGENTS_DIR}")
        for folder, c in found:
            scores = ", ".join(
                f"{be} {s['success_rate']:.2f}"
                for be, s in c.get("heldout", {}).get("scores", {}).items()
            )
            print(
                f"{_shown(folder)}: {c['agent']} on {c['task']} "
                f"{json.dumps(c.get('task_options', {}))}, trained on {c['train_backend']} "
                f"(seed {c['seed']}, {c['steps']} steps)"
                + (f"; held-out {scores}" if scores else "")
            )
        return 0
    for kind, plural in (("backend", "backends"), ("task", "tasks"), ("policy", "policies")):
        print(f"{plural}: {', '.join(registry.names(kind))}")
    return 0


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _cmd_evaluate(args) -> int:
    from sgmp_bench.trained import evaluate, heldout_seeds, load

    agent = load(args.checkpoint)
    backends = args.backend or [agent.card["train_backend"]]
    for b in backends:
        registry.resolve("backend", b)  # a missing engine is named before anything runs
    options = {"object": args.split} if args.split else {}
    if args.episodes is not None and args.episodes < 1:
        raise RunError(f"--episodes must be >= 1, got {args.episodes}")
    if args.randomize:
        agent.randomization()  # refused here, before any episode, when there is none
    seeds = heldout_seeds(agent.card, args.episodes, args.first)
    if args.split:  # an unknown split or object is named before any episode
        try:
            agent.make_env(backends[0], options).close()
        except (KeyError, ValueError) as exc:
            why = exc.args[0] if exc.args else exc
            raise RunError(f"--split {args.split!r}: {why}") from None
    print(
        f"{agent!r}: {len(seeds)} held-out episodes (evaluation seeds "
        f"{seeds[0]}-{seeds[-1]}) per engine",
        file=sys.stderr,
    )
    rows = []
    for b in backends:
        env = agent.make_env(b, options, randomize=args.randomize)
        try:
            r = evaluate(agent, env, seeds=seeds)
        finally:
            env.close()
        rows.append((b, r))
        lo, hi = r["success_ci95"]
        print(
            f"{b:9s} success {r['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]  "
            f"mean return {r['mean_return']:7.2f}  sim errors {r['sim_errors']}",
            flush=True,
        )
    if args.json:
        out = {b: {k: v for k, v in r.items() if k != "records"} for b, r in rows}
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


def _count(text: str) -> int:
    """An integer >= 0 (argparse exits 2 with the message otherwise)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a suite key, e.g. --set episodes=5 (repeatable)",
    )


def build_parser() -> argparse.ArgumentParser:
    from sgmp_bench import __version__

    p = argparse.ArgumentParser(
        prog="sgmp-bench",
        description="Cross-simulator benchmark for spatially-grounded motion primitives "
        "(`python -m sgmp_bench` is the same command).",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = sub.add_parser("run", help="run a suite: evaluate its policies on its backends")
    run.add_argument("suite", nargs="?", help="a suite YAML file, e.g. suites/doublebin.yaml")
    run.add_argument(
        "--resume", metavar="RUN_DIR", help="continue an interrupted run from its checkpoints"
    )
    run.add_argument("--out", help="output folder (default results/<suite>/<timestamp>/)")
    _add_set(run)
    run.add_argument("--quiet", action="store_true", help="no progress bars")
    run.set_defaults(func=_cmd_run)
    tra = sub.add_parser(
        "transfer", help="train on each training backend, evaluate on every backend"
    )
    tra.add_argument("suite", nargs="?", help="a suite YAML file with a transfer block")
    tra.add_argument("--resume", metavar="RUN_DIR", help="continue an interrupted transfer run")
    tra.add_argument(
        "--out",
        help="output folder (default results/<suite>/<timestamp>/); "
        "rerunning into it keeps finished training trials and episodes",
    )
    _add_set(tra)
    tra.add_argument("--quiet", action="store_true", help="no progress bars")
    tra.set_defaults(func=_cmd_transfer)
    rep = sub.add_parser("report", help="write an HTML + Markdown report of a run folder")
    rep.add_argument("run_dir", help="a folder written by `run` or `transfer`")
    rep.add_argument(
        "--critic-step", type=_count, default=0, help="rollout step of the critic maps (>= 0)"
    )
    rep.add_argument("--no-gifs", action="store_true", help="skip the rollout GIFs")
    rep.set_defaults(func=_cmd_report)
    val = sub.add_parser("validate", help="check a suite file and print it resolved")
    val.add_argument("suite", help="a suite YAML file")
    _add_set(val)
    val.set_defaults(func=_cmd_validate)
    sch = sub.add_parser("schema", help="print the JSON Schema of suite files (for editors)")
    sch.add_argument("--out", help="write it to this file (suites/schema.json is committed)")
    sch.set_defaults(func=_cmd_schema)
    par = sub.add_parser("parity", help="measure cross-backend parity and write a report")
    par.add_argument("--out", default="results/parity", help="output folder (default %(default)s)")
    par.add_argument(
        "--backends",
        nargs="+",
        default=["mujoco", "pybullet", "sapien"],
        help="engines to measure (default: %(default)s)",
    )
    par.add_argument(
        "--grasp-tries",
        type=int,
        default=100,
        help="grasps per engine for the grasp-success rate (default %(default)s)",
    )
    par.set_defaults(func=_cmd_parity)
    lst = sub.add_parser("list", help="list the registered backends, tasks and policies")
    lst.add_argument(
        "what",
        nargs="?",
        choices=["registry", "agents"],
        default="registry",
        help="`agents`: the committed trained agents (results/agents/)",
    )
    lst.set_defaults(func=_cmd_list)
    ev = sub.add_parser("evaluate", help="score a trained agent on held-out episodes")
    ev.add_argument("checkpoint", help="a trained agent's folder (see `list agents`)")
    ev.add_argument(
        "--backend",
        action="append",
        choices=registry.names("backend"),
        help="an engine to score on (repeatable; default: the one it was trained on)",
    )
    ev.add_argument("--episodes", type=int, help="episodes per engine (default: the card's)")
    ev.add_argument("--split", help="an object split or object (task option `object`)")
    ev.add_argument(
        "--randomize", action="store_true", help="apply the agent's training randomisation"
    )
    ev.add_argument(
        "--first", type=int, help="the first held-out evaluation index (default: the card's)"
    )
    ev.add_argument("--json", help="also write the scores to this JSON file")
    ev.set_defaults(func=_cmd_evaluate)
    return p


def _sigterm_as_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """A suite's warning as one line, as its errors are; other warnings as Python prints them."""
    if issubclass(category, SuiteWarning):
        print(f"warning: {message}", file=sys.stderr)
    else:
        _show_warning(message, category, filename, lineno, file, line)


_show_warning = warnings.showwarning


def main(argv: list[str] | None = None) -> int:
    warnings.showwarning = _one_line_warning
    args = build_parser().parse_args(argv)
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if in_main else None
    if in_main and args.command in ("run", "transfer"):
        # `kill PID` stops a run as Ctrl-C does: workers are told, checkpoints are written
        signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        return args.func(args)
    except (SuiteError, registry.RegistryError, FileNotFoundError, RunError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a read-only folder, a full disk, a path that is a file ...
        where = f" {exc.filename}" if exc.filename else ""
        print(f"error: cannot write or read{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
