"""Every `proact` subcommand answers `--help` with a usage line and a description, quickly and
without importing the heavy libraries (torch, mujoco) that the commands load when they run."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from proact.cli import build_parser


def _commands(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> list[tuple[str, ...]]:
    out = []
    for action in parser._actions:  # argparse has no public walk over subparsers
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.append((*prefix, name))
                out += _commands(sub, (*prefix, name))
    return out


COMMANDS = _commands(build_parser())


def test_the_command_tree_is_what_the_docs_promise() -> None:
    top = {c[0] for c in COMMANDS}
    assert {
        "data",
        "train",
        "eval",
        "study",
        "sim",
        "workspace",
        "bench",
        "demo",
        "robot",
        "log",
    } <= top
    assert (
        ("robot", "run") in COMMANDS
        and ("robot", "sim") in COMMANDS
        and ("data", "coverage") in COMMANDS
    )


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_every_subcommand_explains_itself(
    command: tuple[str, ...], capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args([*command, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: proact " + " ".join(command)), text[:200]
    assert len(text.splitlines()) >= 3  # a description or options, not a bare usage line


def test_help_does_not_import_torch_or_mujoco() -> None:
    code = (
        "import sys; from proact.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('torch', 'mujoco') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip().splitlines()[-1] == "[]"
