"""Every `proact` subcommand answers `--help` with a usage line and a description, quickly and
without importing the heavy libraries (torch, mujoco) that the commands load when they run."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from proact.cli import build_parser, main


def _walk(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> list[tuple[tuple[str, ...], argparse.ArgumentParser, str | None]]:
    """(command words, its parser, the one-line help its parent lists) of every subcommand at
    any depth, found by walking the parser tree (so a new subcommand is covered without being
    named here)."""
    out = []
    for action in parser._actions:  # argparse has no public walk over subparsers
        if isinstance(action, argparse._SubParsersAction):
            listed = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                out.append(((*prefix, name), sub, listed.get(name)))
                out += _walk(sub, (*prefix, name))
    return out


TREE = _walk(build_parser())
COMMANDS = [command for command, _, _ in TREE]


def _words(text: str) -> str:
    return " ".join(text.split())


def test_the_walk_finds_nested_subcommands() -> None:
    assert len(COMMANDS) == len(set(COMMANDS)) and len(COMMANDS) >= 30, COMMANDS
    assert any(len(c) == 2 for c in COMMANDS) and all(c[0] for c in COMMANDS)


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


@pytest.mark.parametrize(
    ("command", "parser", "listed_help"), TREE, ids=[" ".join(c) for c in COMMANDS]
)
def test_every_subcommand_explains_itself(
    command: tuple[str, ...],
    parser: argparse.ArgumentParser,
    listed_help: str | None,
    capsys: pytest.CaptureFixture,
) -> None:
    """``proact WORDS --help`` through the real entry point exits 0 and prints the usage, the
    command's description (or the one-line help its parent lists for it), and every option."""
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: proact " + " ".join(command)), text[:200]
    assert parser.description or listed_help, f"{' '.join(command)}: no description or help"
    if parser.description:
        assert _words(parser.description) in _words(text), text[:400]
    for action in parser._actions:
        if action.help is argparse.SUPPRESS:
            continue
        for option in action.option_strings:
            assert option in text, f"{' '.join(command)} --help does not list {option}"
    if listed_help:  # the parent's --help (the root's for a top-level command) lists it
        with pytest.raises(SystemExit):
            main([*command[:-1], "--help"])
        parent = _words(capsys.readouterr().out)
        assert command[-1] in parent and _words(listed_help).split(" %(")[0] in parent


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
