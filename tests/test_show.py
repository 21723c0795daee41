"""Pictures of trials: `proact sim show` (proact.sim.show, proact.sim.cli)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from PIL import Image

from proact.data.trial import Trial, write_trial
from proact.sim import cli
from proact.sim.episode import Episode, run_episode
from proact.sim.person_params import PersonParams
from proact.sim.show import load_show_data, render_mujoco, show_trial
from proact.sim.trial_log import write_trial_log
from proact.workspace import builtin_workspace, save_workspace


@pytest.fixture(scope="module")
def episode_log(tmp_path_factory):
    ws = builtin_workspace("evaluation")
    ep = Episode(ws, PersonParams(), "robot_ahead", seed=2, max_time_s=0.4, controller_name="zero")
    log = run_episode(ep, lambda obs: np.zeros(9))
    path = tmp_path_factory.mktemp("ep") / "episode.parquet"
    write_trial_log(path, log)
    return path


def dyad_trial(path, layout="evaluation", n=16):
    t = np.arange(n) / 20.0
    x = 1.8 + 0.5 * t
    pose = np.column_stack(
        [x, np.full(n, 0.875), np.full(n, 0.59), np.zeros(n), np.zeros(n), np.zeros(n), np.ones(n)]
    )
    meta = {
        "pair": "pair01",
        "persons": ["p01", "p02"],
        "layout": layout,
        "behaviour": "normal",
        "object": "container",
        "seed": 0,
        "rate_hz": 20.0,
        "split": "test",
        "source": "sim",
        "roles": {"p01": "leader", "p02": "follower"},
        "events": [{"kind": "collision", "t": 0.5, "detail": "x"}],
    }
    write_trial(path, Trial("p01_t00", t, pose, meta))
    return path


def n_frames(gif):
    with Image.open(gif) as im:
        count = 0
        try:
            while True:
                im.seek(count)
                count += 1
        except EOFError:
            return count


def test_show_writes_png_and_gif_for_an_episode_log(episode_log, tmp_path):
    out = tmp_path / "pics" / "ep.png"
    written = show_trial(episode_log, out=out, gif=True)
    assert written == [out, out.with_suffix(".gif")]
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > 400 and im.size[1] > 400
        assert np.asarray(im.convert("L")).std() > 10  # something is drawn
    assert n_frames(out.with_suffix(".gif")) >= 4  # 0.4 s at 10 frames per second
    data = load_show_data(episode_log)
    assert data.kind == "episode" and data.robot_base is not None and len(data.persons) == 1
    assert data.workspace.name == "evaluation" and data.reference is not None


def test_show_finds_the_layout_of_a_dyad_trial_in_its_dataset(tmp_path):
    root = tmp_path / "dataset"
    ws = builtin_workspace("train_open")
    save_workspace(
        ws.with_reference_path([[0.5, 0.5], [2.0, 0.5]]) if ws.reference_path is None else ws,
        root / "layouts" / "custom_room.yaml",
    )
    trial = dyad_trial(root / "trials" / "p01_t00.parquet", layout="custom_room")
    data = load_show_data(trial)
    assert data.kind == "dyad" and data.workspace is not None and data.workspace.name == ws.name
    assert [p[0] for p in data.persons] == ["p01", "p02"]
    # the leader at end A in front (+x), the follower behind
    assert data.persons[0][1][0, 0] > data.pose7[0, 0] > data.persons[1][1][0, 0]
    written = show_trial(trial, gif=True)
    assert [p.name for p in written] == ["p01_t00.png", "p01_t00.gif"]
    assert all(p.stat().st_size > 1000 for p in written)


def test_show_uses_a_builtin_layout_or_the_layout_option(tmp_path):
    trial = dyad_trial(tmp_path / "loose.parquet")  # not in a dataset: the built-in "evaluation"
    assert load_show_data(trial).workspace.name == "evaluation"
    assert load_show_data(trial, layout="train_corner").workspace.name == "train_corner"
    with pytest.raises(FileNotFoundError, match="layout"):
        load_show_data(trial, layout="no_such_layout")
    unknown = dyad_trial(tmp_path / "unknown.parquet", layout="somewhere")
    assert load_show_data(unknown).workspace is None  # drawn without walls
    assert show_trial(unknown)[0].is_file()
    with pytest.raises(FileNotFoundError):
        show_trial(tmp_path / "missing.parquet")


def test_cli_sim_show(episode_log, tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="proact")
    cli.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "cli.png"
    args = parser.parse_args(["sim", "show", str(episode_log), "--out", str(out), "--gif"])
    assert args.func(args) == 0
    assert out.is_file() and out.with_suffix(".gif").is_file()
    assert str(out) in capsys.readouterr().out


@pytest.mark.filterwarnings(
    "ignore:.*DISPLAY", "ignore:.*GLFW library"
)  # GLFW on a headless machine without MUJOCO_GL
def test_mujoco_render_where_a_gl_backend_exists(episode_log, tmp_path):
    data = load_show_data(episode_log)
    try:
        out = render_mujoco(data, tmp_path / "render.png", width=160, height=120)
    except RuntimeError as exc:
        pytest.skip(f"no GL backend: {exc}")
    with Image.open(out) as im:
        assert im.size == (160, 120)
    with pytest.raises(ValueError, match="episode log"):
        render_mujoco(load_show_data(dyad_trial(tmp_path / "d.parquet")), tmp_path / "x.png")
