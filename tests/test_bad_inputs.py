"""The bad-input corpus (tests/bad_inputs/cases.yaml): every file is accepted, warned or rejected
as documented, through the command line a user types, with one line per warning or error, no
traceback, no Python source line, and nothing half-written."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest
import yaml

from proact import cli

HERE = Path(__file__).resolve().parent / "bad_inputs"
CASES = yaml.safe_load((HERE / "cases.yaml").read_text(encoding="utf-8"))
#: A Python source location as the default warnings.showwarning prints it ("x.py:145: ").
SOURCE_LINE = re.compile(r"\.py:\d+")


def _case_id(case: dict) -> str:
    files = case["file"] if isinstance(case["file"], list) else [case["file"]]
    args = [Path(a).stem if "{corpus}" in a else a.strip("-") for a in case.get("args", [])]
    return "+".join(Path(f).stem for f in files) + ("-" + "_".join(args) if args else "")


def _tree(root: Path) -> dict[str, str]:
    return (
        {
            str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts
        }
        if root.exists()
        else {}
    )


def _check_streams(err: str) -> list[str]:
    assert "Traceback" not in err
    assert not SOURCE_LINE.search(err), err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    for ln in lines:
        assert ln.startswith(("proact: warning: ", "proact: error: ")), ln
    return lines


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
def test_bad_input(case: dict, tmp_path: Path, capsys) -> None:
    files = [
        str(HERE / f) for f in (case["file"] if isinstance(case["file"], list) else [case["file"]])
    ]
    expect, fragment = case["expect"], case.get("fragment", "")
    assert expect in ("accepted", "warned", "rejected")
    before = _tree(HERE)

    if case["run"] in (
        "cohort",
        "study",
    ):  # library loaders: a rejected file must not start a study
        from proact.sim.cohort import load_cohort
        from proact.study.config import load_study_config

        load = load_cohort if case["run"] == "cohort" else load_study_config
        assert expect == "rejected"
        with pytest.raises(ValueError) as info:
            load(files[0])
        assert fragment in str(info.value)
        assert "\n" not in str(info.value)
        return

    if case["run"] == "workspace":
        rc, out, err = _run(["workspace", "show", *files, "--json"], capsys)
        lines = _check_streams(err)
        assert expect == "rejected"
        assert rc == 2 and out == ""
        assert (
            len(lines) == 1 and lines[0].startswith("proact: error: ") and fragment in lines[0]
        ), err
        return

    assert case["run"] == "import"
    out_dir = tmp_path / "ds"
    args = [a.replace("{corpus}", str(HERE)) for a in case.get("args", [])]
    argv = ["data", "import", *files, "--out", str(out_dir), "--pair", "p1", *args]
    rc, out, err = _run(argv, capsys)
    lines = _check_streams(err)
    warnings_ = [ln for ln in lines if ln.startswith("proact: warning: ")]
    errors = [ln for ln in lines if ln.startswith("proact: error: ")]
    assert _tree(HERE) == before  # the corpus itself is never touched
    if expect == "rejected":
        assert rc == 2, (out, err)
        assert len(errors) == 1 and fragment in errors[0], err
        assert not out_dir.exists() or not any(out_dir.rglob("*")), "a rejected import wrote files"
        return

    assert rc == 0, err
    assert not errors
    if expect == "accepted":
        assert warnings_ == [], err
    else:
        assert warnings_ and any(fragment in w for w in warnings_), err
    from proact.data.trial import open_dataset

    ds = open_dataset(out_dir)
    assert len(ds) == case["trials"]
    assert not list(out_dir.rglob("*.tmp")), "temporary files left behind"

    # the same import with --json -q: nothing on stderr, the summary lists the warnings
    rc, out, err = _run(
        [
            "-q",
            *argv[: argv.index("--out") + 1],
            str(tmp_path / "ds_json"),
            *argv[argv.index("--out") + 2 :],
            "--json",
        ],
        capsys,
    )
    assert rc == 0 and err == "", err
    summary = json.loads(out)
    assert summary["imported"] == case["trials"]
    listed = [w["message"] for w in summary["warnings"]]
    assert listed == [w[len("proact: warning: ") :] for w in warnings_]
    for w in summary["warnings"]:
        assert w["category"] == "DataWarning" and w["file"] and "\n" not in w["message"]


def test_rejected_file_leaves_an_existing_dataset_unchanged(tmp_path: Path, capsys) -> None:
    out_dir = tmp_path / "ds"
    assert (
        cli.main(
            ["data", "import", str(HERE / "csv/good.csv"), "--out", str(out_dir), "--pair", "p1"]
        )
        == 0
    )
    before = _tree(out_dir)
    rc, _, err = _run(
        ["data", "import", str(HERE / "csv/time_ms.csv"), "--out", str(out_dir), "--pair", "p2"],
        capsys,
    )
    assert rc == 2 and "--time-unit ms" in err
    assert _tree(out_dir) == before


def test_quiet_after_the_subcommand_and_warning_counts(tmp_path: Path, capsys) -> None:
    rc, _, err = _run(
        ["data", "import", str(HERE / "csv/gap.csv"), "--out", str(tmp_path / "a"), "-q"], capsys
    )
    assert rc == 0 and err == ""
    # the same warning twice (two sources with one text) is printed once with a count
    import warnings

    sink = cli.CliWarnings()
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = sink.showwarning
        for _ in range(3):
            warnings.warn("x.csv: line 3: something was repaired", UserWarning, stacklevel=1)
    assert sink.as_json() == [
        {
            "message": "x.csv: line 3: something was repaired",
            "category": "UserWarning",
            "file": None,
            "line": None,
            "count": 3,
        }
    ]


def test_corpus_files_are_what_make_corpus_writes(tmp_path: Path, monkeypatch) -> None:
    """The committed files match the generator (so a reviewer can read what each one is)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_corpus", HERE / "make_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    copy = tmp_path / "corpus"
    monkeypatch.setattr(mod, "HERE", copy)
    copy.mkdir()
    mod.main()
    expected = _tree(copy)
    actual = {k: v for k, v in _tree(HERE).items() if k in expected}
    assert actual == expected
    assert set(expected) == {k for k in _tree(HERE) if k not in ("cases.yaml", "make_corpus.py")}


def test_rosbag_with_a_tracking_glitch_is_split_with_the_message_number(
    tmp_path: Path, capsys
) -> None:
    """Bags are binary, so this one is written here; the same checks apply (message numbers)."""
    import numpy as np

    from test_importers import carry, pose_msg, write_bag

    t, pose = carry(n=300, t0=50.0)
    pose[120, 1] += 0.9  # one message out and back
    bag = tmp_path / "take_bag"
    write_bag(
        bag,
        "mcap",
        [
            ("/box", "geometry_msgs/msg/PoseStamped", int(tk * 1e9), pose_msg(tk, pk))
            for tk, pk in zip(t, pose, strict=True)
        ],
    )
    rc, out, err = _run(
        ["data", "import", str(bag), "--out", str(tmp_path / "ds"), "--pair", "p1", "--json"],
        capsys,
    )
    lines = _check_streams(err)
    assert rc == 0 and any("message 120: position jump of 0.901 m" in ln for ln in lines), err
    summary = json.loads(out)
    assert summary["imported"] == 2 and summary["warnings"][0]["line"] == "message 120"
    rc, _, err = _run(
        ["data", "import", str(bag), "--out", str(tmp_path / "ds2"), "--on-jump", "reject"], capsys
    )
    assert rc == 2 and "message 120, columns 'position.x'..'orientation.w': position jump" in err
    assert not (tmp_path / "ds2").exists()
    assert np.isfinite(pose).all()
