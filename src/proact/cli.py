"""The `proact` command line.

Each command lives in the module that owns it; this file only assembles the parser.
A command module exposes `add_parser(subparsers)` which registers itself and sets
`func` (called with the parsed args, returns an exit code). Imports of heavy modules
(torch, mujoco) happen inside the command functions so `proact --help` stays fast.

Warnings (:class:`CliWarnings`): every command runs with one warning format installed. Each
warning -- Python ``warnings`` (e.g. :class:`proact.data.checks.DataWarning`, which names the
file and line) and ``logging`` records at WARNING -- is printed as one line
``proact: warning: FILE: line N: what was done`` on stderr (no Python source lines), repeats of
the same text once with a count at the end; ``-q`` / ``--quiet`` silences them. A command whose
``--json`` output is one JSON object gets a ``"warnings"`` list added to it (each entry
``{"message", "category", "file", "line", "count"}``), so scripts learn that a file was split,
converted or normalised even with ``-q``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import logging
import os
import sys
import warnings
from typing import Any, TextIO

from proact import __version__
from proact.errors import ProactError

# Modules that register top-level commands, in the order `--help` lists them.
COMMAND_MODULES = [
    "proact.data.cli",
    "proact.learning.cli",
    "proact.sim.cli",
    "proact.ros2.log_cli",
    "proact.ros2.robot_cli",
    "proact.study.cli",
    "proact.study.study_cli",
    "proact.workspace.cli",
    "proact.bench.cli",
    "proact.demo",
]

WARNING_PREFIX = "proact: warning: "
ERROR_PREFIX = "proact: error: "
#: What the command line reports as one ``proact: error:`` line, without a traceback: PROACT's
#: own errors (bad input, see :mod:`proact.errors`) and the operating system refusing a path the
#: user named. Every other exception is a programming error and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (
    ProactError,
    FileNotFoundError,
    FileExistsError,
    PermissionError,
    IsADirectoryError,
    NotADirectoryError,
)
#: Set while a command runs, so worker processes it spawns (study executors) print their warnings
#: in the same one-line format (``proact/__init__.py`` reads it): ``line`` or ``quiet``.
WORKER_ENV = "PROACT_WARNINGS"


def _is_own(message: object, category: type[Warning]) -> bool:
    """PROACT's warnings (and plain UserWarnings) print as they are; a library's other
    categories (DeprecationWarning, RuntimeWarning, ...) get their name in front."""
    return (
        hasattr(message, "source")
        or category.__module__.startswith("proact")
        or category is UserWarning
    )


def install_worker_format(mode: str) -> None:
    """In a worker process: warnings as one ``proact: warning:`` line (``quiet``: none). Their
    warnings reach the worker's stderr only, not the parent's ``--json`` summary."""

    def show(message, category, filename, lineno, file=None, line=None):
        if mode == "quiet":
            return
        text = " ".join(str(message).split())
        if not _is_own(message, category):
            text = f"{category.__name__}: {text}"
        print(WARNING_PREFIX + text, file=sys.stderr)

    warnings.showwarning = show


class CliWarnings:
    """Collects the warnings of one command and prints each as one line (see the module doc)."""

    def __init__(self, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.quiet = quiet
        self.stream = stream
        self.entries: list[dict[str, Any]] = []
        self._index: dict[str, int] = {}

    def _out(self) -> TextIO:
        return self.stream if self.stream is not None else sys.stderr

    def add(
        self, message: str, category: str, file: str | None = None, line: str | None = None
    ) -> None:
        text = " ".join(str(message).split())  # one line, whatever the message held
        if text in self._index:
            self.entries[self._index[text]]["count"] += 1
            return
        self._index[text] = len(self.entries)
        self.entries.append(
            {"message": text, "category": category, "file": file, "line": line, "count": 1}
        )
        if not self.quiet:
            print(WARNING_PREFIX + text, file=self._out())

    def showwarning(
        self,
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        """Replacement for :func:`warnings.showwarning`: no source file, line number or code."""
        text = str(message)
        name = category.__name__
        if not _is_own(message, category):
            text = f"{name}: {text}"
        self.add(text, name, getattr(message, "source", None), getattr(message, "line", None))

    def finish(self) -> None:
        """The count of repeated warnings, once, after the command."""
        if self.quiet:
            return
        for e in self.entries:
            if e["count"] > 1:
                print(
                    f"{WARNING_PREFIX}(the warning above repeated {e['count']} "
                    f"times) {e['message']}",
                    file=self._out(),
                )

    def as_json(self) -> list[dict[str, Any]]:
        return [dict(e) for e in self.entries]


class _WarningLogHandler(logging.Handler):
    """Routes logging records at WARNING into :class:`CliWarnings`; ERROR and above, and INFO
    or DEBUG with ``-v``, keep the plain log format."""

    def __init__(self, sink: CliWarnings) -> None:
        super().__init__(level=logging.WARNING)
        self.sink = sink

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno != logging.WARNING:
            return
        try:
            self.sink.add(record.getMessage(), "log:" + record.name)
        except Exception:  # pragma: no cover - logging must never raise
            self.handleError(record)


class _BelowWarning(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno != logging.WARNING


def _add_quiet_everywhere(parser: argparse.ArgumentParser) -> None:
    """``-q`` after any subcommand too (``proact data import ... -q``), without overriding a
    ``-q`` given before it."""
    for action in parser._actions:  # argparse has no public walk over subparsers
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                if (
                    "-q" not in sub._option_string_actions
                    and "--quiet" not in sub._option_string_actions
                ):
                    sub.add_argument(
                        "-q",
                        "--quiet",
                        action="store_true",
                        default=argparse.SUPPRESS,
                        help="no warning lines on stderr (--json summaries still list them)",
                    )
                _add_quiet_everywhere(sub)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="proact",
        description=(
            "PROACT: proactive human-robot collaborative transport. A learned model predicts the "
            "carried object's next body twists; an admittance layer and a whole-body QP turn them "
            "into arm and base velocities at 500 Hz."
        ),
    )
    parser.add_argument("--version", action="version", version=f"proact {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)"
    )
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=False,
        help=(
            "no warning lines on stderr (--json summaries still list them); also after a subcommand"
        ),
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(subparsers)
    _add_quiet_everywhere(parser)
    return parser


def _with_warnings(text: str, sink: CliWarnings) -> str:
    """``--json`` output with the warnings added, when it is one JSON object; else unchanged."""
    try:
        obj = json.loads(text)
    except ValueError:
        return text
    if not isinstance(obj, dict):
        return text
    obj["warnings"] = sink.as_json()
    return json.dumps(obj, indent=2) + "\n"


def run_command(args: argparse.Namespace, sink: CliWarnings) -> int:
    """``args.func(args)`` with the one warning format installed; ``--json`` output gains the
    warnings. User errors (:data:`USER_ERRORS`) print one ``proact: error:`` line; any other
    exception propagates with its traceback."""
    as_json = bool(getattr(args, "json", False))
    captured = io.StringIO()
    root = logging.getLogger()
    handler = _WarningLogHandler(sink)
    below = _BelowWarning()
    plain = list(root.handlers)
    for h in plain:
        h.addFilter(below)
    root.addHandler(handler)
    rc = 2
    previous_env = os.environ.get(WORKER_ENV)
    os.environ[WORKER_ENV] = "quiet" if sink.quiet else "line"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter(
                "always", UserWarning
            )  # every data warning, also on a re-run in one process
            warnings.showwarning = sink.showwarning
            try:
                with contextlib.redirect_stdout(captured) if as_json else contextlib.nullcontext():
                    rc = int(args.func(args) or 0)
            except USER_ERRORS as exc:  # bad input or a refused path: one line, no traceback
                print(f"{ERROR_PREFIX}{exc}", file=sys.stderr)
                rc = 2
    finally:
        if previous_env is None:
            os.environ.pop(WORKER_ENV, None)
        else:
            os.environ[WORKER_ENV] = previous_env
        root.removeHandler(handler)
        for h in plain:
            h.removeFilter(below)
        if as_json:
            text = captured.getvalue()
            sys.stdout.write(_with_warnings(text, sink) if text.strip() else text)
        sink.finish()
    return rc


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return run_command(args, CliWarnings(quiet=bool(getattr(args, "quiet", False))))


if __name__ == "__main__":
    sys.exit(main())
