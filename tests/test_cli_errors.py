"""The command line tells bad input from a bug: PROACT's own errors (:mod:`proact.errors`) and a
refused path print one ``proact: error:`` line and exit 2; any other exception -- a programming
error, even when it is a plain ``ValueError`` -- propagates with its traceback."""

from __future__ import annotations

import argparse

import pytest

from proact import cli
from proact.config_files import DuplicateKeyError
from proact.errors import ConfigError, DataFileError, InputError, ProactError


def _parser_with(func) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="proact")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    parser.add_argument("-q", "--quiet", action="store_true", default=False)
    sub = parser.add_subparsers(dest="command")
    boom = sub.add_parser("boom")
    boom.set_defaults(func=func)
    return parser


def _raising(exc: BaseException):
    def func(args: argparse.Namespace) -> int:
        raise exc

    return func


@pytest.mark.parametrize(
    "exc",
    [
        InputError("--foo: expected a number, got 'x'"),
        ConfigError("robot.yaml: field 'joints' is missing"),
        DataFileError("trial.parquet: column 't' is missing"),
        DuplicateKeyError("line 3: duplicate key 'a'"),
        FileNotFoundError("nowhere.csv: not found"),
        IsADirectoryError("out: is a directory"),
        PermissionError("out: permission denied"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_user_errors_print_one_line(exc: BaseException, monkeypatch, capsys) -> None:
    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(_raising(exc)))
    assert cli.main(["boom"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == [f"proact: error: {exc}"], captured.err
    assert "Traceback" not in captured.err


@pytest.mark.parametrize(
    "exc",
    [
        ValueError("operands could not be broadcast together with shapes (3,) (4,)"),
        TypeError("unsupported operand type(s) for +: 'NoneType' and 'int'"),
        KeyError("joint_states"),
        RuntimeError("impossible state"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_programming_errors_keep_their_traceback(exc: Exception, monkeypatch, capsys) -> None:
    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(_raising(exc)))
    with pytest.raises(type(exc)) as info:
        cli.main(["boom"])
    assert info.value is exc
    assert "proact: error:" not in capsys.readouterr().err


def test_a_programming_error_inside_json_output_still_propagates(capsys) -> None:
    args = argparse.Namespace(json=True, func=_raising(ValueError("a bug")))
    with pytest.raises(ValueError, match="a bug"):
        cli.run_command(args, cli.CliWarnings())
    assert "proact: error:" not in capsys.readouterr().err


def test_the_error_hierarchy() -> None:
    # InputError stays a ValueError for callers written against the plain ValueError.
    assert issubclass(InputError, ValueError) and issubclass(InputError, ProactError)
    assert issubclass(ConfigError, InputError) and issubclass(DataFileError, InputError)
    assert issubclass(DuplicateKeyError, ConfigError)
    assert not issubclass(ValueError, cli.USER_ERRORS)
    assert not issubclass(TypeError, cli.USER_ERRORS)


def test_no_robot_data_is_one_line_and_still_a_timeout() -> None:
    from proact.ros2.interface import NoRobotDataError

    assert issubclass(NoRobotDataError, TimeoutError) and issubclass(NoRobotDataError, ProactError)
    assert issubclass(NoRobotDataError, cli.USER_ERRORS)
