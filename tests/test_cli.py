"""The command line as a user meets it: version, help text, listing, a quiet engine start."""

from __future__ import annotations

import argparse

import pytest

from sgmp_bench import __version__
from sgmp_bench.cli import build_parser, main


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"sgmp-bench {__version__}"


def _all_actions(parser: argparse.ArgumentParser, path: str = ""):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _all_actions(sub, f"{path} {name}")
        else:
            yield path, action


def test_every_option_and_command_has_help_text():
    parser = build_parser()
    missing = [
        f"{path} {'/'.join(a.option_strings) or a.dest}"
        for path, a in _all_actions(parser)
        if not a.help
    ]
    assert missing == []
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    assert set(helps) == set(sub.choices) and all(helps.values())


def test_list_names_every_kind(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "policys" not in out
    lines = dict(line.split(": ", 1) for line in out.strip().splitlines())
    assert set(lines) == {"backends", "tasks", "policies"}
    assert "hacman_pp" in lines["policies"] and "pybullet" in lines["backends"]


def test_pybullet_starts_without_printing(capfd):
    from sgmp_bench.env import SgmpEnv

    capfd.readouterr()
    env = SgmpEnv("LiftCube-v0", "pybullet", camera_size=64)
    env.reset(seed=0)
    env.close()
    out = capfd.readouterr().out
    assert "argv[0]" not in out, out


def test_the_console_script_is_installed():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "sgmp-bench"]
    assert ep.value == "sgmp_bench.cli:main"
