"""Plausibility checks of imported motion, the duplicate-key reader, and the CLI warning format."""

from __future__ import annotations

import json
import logging
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact import cli
from proact.config_files import loads_json_strict, loads_yaml_strict, read_mapping_file
from proact.data import plausibility
from proact.data.checks import DataWarning, suggest_time_unit, validate_and_clean
from proact.errors import DataFileError


def carry(rate: float, seconds: float = 10.0, speed: float = 0.6):
    n = int(rate * seconds)
    t = np.arange(n) / rate
    pos = np.column_stack([speed * t, 0.3 * np.sin(t), np.full(n, 0.8)])
    q = Rotation.from_rotvec(np.column_stack([np.zeros(n), np.zeros(n), 0.4 * t])).as_quat()
    return t, np.column_stack([pos, q])


@pytest.mark.parametrize("rate", [20.0, 100.0, 120.0, 240.0, 1000.0])
def test_noisy_jittery_recordings_are_not_implausible(rate):
    """1 mm position noise, 0.3 deg orientation noise and 20 % time-stamp jitter at any mocap
    rate: no jump, no speed or acceleration error, no warning."""
    rng = np.random.default_rng(int(rate))
    t, pose = carry(rate)
    pose[:, :3] += rng.normal(0.0, 0.001, (len(t), 3))
    noise = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(0.3), (len(t), 3)))
    pose[:, 3:] = (noise * Rotation.from_quat(pose[:, 3:])).as_quat()
    t = np.sort(t + rng.uniform(-0.1, 0.1, len(t)) / rate)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (seg,) = validate_and_clean(t, pose, "src")
    assert len(seg[0]) == len(t)


def test_brisk_but_real_motion_is_accepted():
    """3 m/s (hurrying) with a 1 rad/s turn is a carried object."""
    t, pose = carry(200.0, speed=3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        validate_and_clean(t, pose, "src")


def test_jump_split_or_rejected_with_line_and_value():
    t, pose = carry(100.0, seconds=3.0)
    pose[150:, 0] += 1.0
    labels = [f"line {i + 2}" for i in range(len(t))]
    with pytest.warns(
        DataWarning, match=r"line 152: position jump of 1.01 m in 0.01 s after line 151 \(101 m/s"
    ) as rec:
        segs = validate_and_clean(t, pose, "f.csv", row_labels=labels)
    assert [len(s[0]) for s in segs] == [150, 150]
    w = rec[0].message
    assert (w.source, w.line) == ("f.csv", "line 152")
    with pytest.raises(
        ValueError, match=r"f.csv: line 152, columns 'x'..'qw': position jump of 1.01 m"
    ):
        validate_and_clean(t, pose, "f.csv", row_labels=labels, on_jump="reject")


def test_glitch_of_a_few_frames_is_dropped_not_kept_as_a_trial():
    t, pose = carry(100.0, seconds=3.0)
    pose[100:103, 1] += 0.5  # a swapped marker set held for 3 frames
    with pytest.warns(DataWarning) as rec:
        segs = validate_and_clean(t, pose, "src")
    assert [len(s[0]) for s in segs] == [100, 197]
    assert any("the glitch itself" in str(w.message) for w in rec)


def test_sustained_speed_and_acceleration_are_rejected():
    t, pose = carry(500.0, seconds=3.0)
    fast = pose.copy()
    fast[:, 0] = 6.0 * t  # 6 m/s over 1.2 cm steps: not jumps, but far too fast
    with pytest.raises(
        ValueError, match=r"row \d+ to row \d+, columns 'x'..'z': the object moves .* \(6.01 m/s"
    ):
        validate_and_clean(t, fast, "src")
    jerk = pose.copy()
    jerk[:, 0] = np.where(
        t < 1.5, 0.0, 1.5 * (t - 1.5) * 3
    )  # 0 -> 4.5 m/s at once: > 10 m/s^2 over 0.1 s
    with pytest.raises(ValueError, match=r"acceleration .* m/s\^2 over 0.1 s windows"):
        validate_and_clean(t, jerk, "src")


def test_time_unit_suggestions():
    assert suggest_time_unit(5.0) == "ms"
    assert suggest_time_unit(5000.0) == "us"
    assert suggest_time_unit(5e6) == "ns"
    assert suggest_time_unit(5e-6, "ms") == "s"  # seconds read as milliseconds
    assert suggest_time_unit(0.005) is None
    t, pose = carry(200.0, seconds=2.0)
    with pytest.raises(ValueError, match=r"looks like milliseconds: pass --time-unit ms"):
        validate_and_clean(t * 1000.0, pose, "src", time_unit="s")
    with pytest.raises(ValueError, match=r"every step would be a gap"):
        validate_and_clean(t * 1000.0, pose, "bag")
    # a 2 Hz recording: no unit makes it a mocap rate; the gap threshold is named instead
    with pytest.raises(ValueError, match=r"--gap-threshold"):
        validate_and_clean(np.arange(10) * 0.5, pose[:10], "src")
    with pytest.raises(ValueError, match=r"faster than 10000 Hz.*pass --time-unit s"):
        validate_and_clean(t * 1e-3, pose, "src", time_unit="ms")


def test_limits_are_documented_constants():
    assert plausibility.MAX_OBJECT_SPEED == 5.0 and plausibility.MAX_OBJECT_ACCEL == 10.0
    assert (
        plausibility.MAX_OBJECT_ANGULAR_SPEED == 10.0 and plausibility.PLAUSIBILITY_WINDOW_S == 0.1
    )
    for name in ("MAX_OBJECT_SPEED", "MAX_OBJECT_ACCEL", "JUMP_MIN_STEP_M", "JUMP_MIN_ANGLE_RAD"):
        assert name in plausibility.__doc__ or name in plausibility.__all__


# --------------------------------------------------------------------------- duplicate keys


def test_duplicate_keys_rejected_merge_keys_allowed(tmp_path):
    with pytest.raises(ValueError, match=r"line 3: duplicate key 'a' \(first given on line 2\)"):
        loads_yaml_strict("top:\n  a: 1\n  a: 2\n")
    with pytest.raises(ValueError, match="duplicate key 'x'"):
        loads_json_strict('[{"x": 1, "x": 2}]')
    assert loads_yaml_strict("b: &b {x: 1, y: 2}\nd:\n  <<: *b\n  y: 3\n")["d"] == {"x": 1, "y": 3}
    f = tmp_path / "layout.yml"
    f.write_text("name: a\nname: b\n")
    with pytest.raises(
        ValueError, match=r"layout.yml: workspace file: line 2: duplicate key 'name'"
    ):
        read_mapping_file(f, "workspace file")
    g = tmp_path / "bad.json"
    g.write_text('{"a": 1,\n "b": }')
    with pytest.raises(
        ValueError, match=r"bad.json: line 2, column 7: not valid JSON, cannot parse"
    ):
        read_mapping_file(g, "study config file")


# --------------------------------------------------------------------------- CLI warnings


def test_cli_warning_format_for_python_and_logging_warnings(capsys):
    sink = cli.CliWarnings()

    def func(args):
        warnings.warn(DataWarning("a.csv: line 7: normalised", "a.csv", "line 7"), stacklevel=1)
        warnings.warn("a library\nsays this", DeprecationWarning, stacklevel=1)
        logging.getLogger("proact.test").warning("zero-velocity command: %s", "stale")
        logging.getLogger("proact.test").warning("zero-velocity command: %s", "stale")
        print(json.dumps({"ok": True}))
        return 0

    import argparse

    rc = cli.run_command(argparse.Namespace(func=func, json=True), sink)
    out, err = capsys.readouterr()
    assert rc == 0
    assert err.splitlines() == [
        "proact: warning: a.csv: line 7: normalised",
        "proact: warning: DeprecationWarning: a library says this",
        "proact: warning: zero-velocity command: stale",
        "proact: warning: (the warning above repeated 2 times) zero-velocity command: stale",
    ]
    summary = json.loads(out)
    assert summary["ok"] is True
    assert [w["count"] for w in summary["warnings"]] == [1, 1, 2]
    assert summary["warnings"][0] == {
        "message": "a.csv: line 7: normalised",
        "category": "DataWarning",
        "file": "a.csv",
        "line": "line 7",
        "count": 1,
    }


def test_cli_quiet_and_errors(capsys):
    import argparse

    def bad(args):
        warnings.warn(DataWarning("x: repaired", "x"), stacklevel=1)
        raise DataFileError("x: line 3: broken")

    rc = cli.run_command(argparse.Namespace(func=bad, json=False), cli.CliWarnings(quiet=True))
    out, err = capsys.readouterr()
    assert rc == 2 and out == "" and err == "proact: error: x: line 3: broken\n"


def test_quiet_flag_parses_before_and_after_the_subcommand():
    parser = cli.build_parser()
    assert parser.parse_args(["-q", "workspace", "list"]).quiet is True
    assert parser.parse_args(["workspace", "list", "-q"]).quiet is True
    assert parser.parse_args(["workspace", "list"]).quiet is False


def test_worker_processes_print_the_same_one_line_format():
    """A process spawned during a command (study executors use `spawn`) imports proact with
    PROACT_WARNINGS set and prints warnings as one line, without a source location."""
    import os
    import subprocess
    import sys

    code = "import proact, warnings; warnings.warn('two\\nlines', RuntimeWarning)"
    for mode, expected in (("line", "proact: warning: RuntimeWarning: two lines\n"), ("quiet", "")):
        env = {**os.environ, cli.WORKER_ENV: mode}
        res = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
        )
        assert res.returncode == 0 and res.stderr == expected


def test_run_command_sets_and_restores_the_worker_variable(monkeypatch):
    import argparse
    import os

    monkeypatch.delenv(cli.WORKER_ENV, raising=False)
    seen = {}
    cli.run_command(
        argparse.Namespace(
            func=lambda a: seen.setdefault("v", os.environ.get(cli.WORKER_ENV)) and 0
        ),
        cli.CliWarnings(quiet=True),
    )
    assert seen["v"] == "quiet" and cli.WORKER_ENV not in os.environ


def test_shipped_yaml_and_json_files_have_no_duplicate_keys():
    """The built-in layouts and cohorts are read with the plain parser; keep them strict-clean."""
    from pathlib import Path

    import proact

    root = Path(proact.__file__).resolve().parent
    files = [p for p in root.rglob("*") if p.suffix in (".yaml", ".yml", ".json") and p.is_file()]
    assert len(files) >= 8
    for f in files:
        read_mapping_file(f, "shipped file")


def test_other_project_warnings_with_a_source_share_the_format(capsys):
    """e.g. the workspace team checks' LayoutWarning(message, source)."""
    import argparse

    class SomeWarning(UserWarning):
        def __init__(self, message, source=None):
            super().__init__(message)
            self.source = source

    def func(args):
        warnings.warn(
            SomeWarning("room.yaml: start: shifted 1.0 m along the route", "room.yaml"),
            stacklevel=1,
        )
        print(json.dumps({}))

    cli.run_command(argparse.Namespace(func=func, json=True), cli.CliWarnings())
    out, err = capsys.readouterr()
    assert err == "proact: warning: room.yaml: start: shifted 1.0 m along the route\n"
    assert json.loads(out)["warnings"][0]["file"] == "room.yaml"
