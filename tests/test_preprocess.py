"""Preprocessing invariants (proact.data.preprocess), on synthetic trials made here."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact.data.preprocess import (
    STATE_DIM,
    WindowConfig,
    WindowSet,
    build_windows,
    downsample,
    make_model_inputs,
    make_model_inputs_from_poses,
    model_inputs_batch,
    object_twists,
    reference_path_from_trials,
    reference_paths_by_layout,
)
from proact.data.trial import Trial
from proact.geometry.lie import matrix_to_pose7, pose7_to_matrix, quat_make_continuous, se3_exp
from proact.geometry.polyline import local_segments

RATE = 200.0
XI = np.array([0.5, 0.05, 0.01, 0.02, -0.03, 0.25])  # a constant body twist (m/s, rad/s)


def meta(pair="pair01", layout="lab", rate=RATE):
    return {
        "pair": pair,
        "persons": [],
        "layout": layout,
        "behaviour": "normal",
        "object": "stretcher",
        "seed": 0,
        "rate_hz": rate,
        "split": "train",
        "source": "test",
    }


def constant_twist_trial(trial_id="c", n=3001, rate=RATE, xi=XI, pair="pair01", T0=None):
    """T_k = T_0 exp(k Δt ξ): constant body twist ξ, sampled at `rate`."""
    T0 = np.eye(4) if T0 is None else T0
    k = np.arange(n)[:, None]
    T = T0 @ se3_exp(k * xi / rate)
    pose = matrix_to_pose7(T)
    pose[:, 3:] = quat_make_continuous(pose[:, 3:])
    return Trial(trial_id, np.arange(n) / rate, pose, meta(pair, rate=rate))


def arc_trial(
    trial_id, radius=3.0, offset=0.0, n=2001, speed=0.7, pair="pair01", noise=0.0, seed=0
):
    """Object centre on a quarter circle of `radius` + `offset` about the origin, heading along
    it."""
    rng = np.random.default_rng(seed)
    r = radius + offset
    s = np.linspace(0.0, 1.0, n) ** 1.2  # uneven speed along the arc
    phi = s * np.pi / 2
    pos = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, 0.8)])
    pos[:, :2] += rng.normal(0.0, noise, (n, 2))
    yaw = phi + np.pi / 2
    q = quat_make_continuous(
        Rotation.from_rotvec(np.column_stack([np.zeros(n), np.zeros(n), yaw])).as_quat()
    )
    t = np.arange(n) * (r * np.pi / 2 / speed) / (n - 1)
    return Trial(trial_id, t, np.column_stack([pos, q]), meta(pair, rate=1 / (t[1] - t[0])))


# --------------------------------------------------------------------------- downsampling, twists


def test_downsample_takes_every_nth_sample():
    tr = constant_twist_trial(n=401)
    d = downsample(tr, 20.0)
    np.testing.assert_array_equal(d.t, tr.t[::10])
    np.testing.assert_array_equal(d.pose7, tr.pose7[::10])
    assert d.meta["rate_hz"] == 20.0 and d.meta["downsampled_from_hz"] == 200.0
    d120 = downsample(constant_twist_trial(n=121, rate=120.0), 20.0)
    assert d120.n_samples == 21 and np.allclose(np.diff(d120.t), 0.05)


def test_downsample_irregular_input_resamples_in_time():
    tr = constant_twist_trial(n=2001)
    rng = np.random.default_rng(1)
    keep = np.sort(rng.choice(np.arange(1, 2000), 600, replace=False))
    irregular = Trial("irr", tr.t[np.r_[0, keep, 2000]], tr.pose7[np.r_[0, keep, 2000]], tr.meta)
    d = downsample(irregular, 20.0)
    assert np.allclose(np.diff(d.t), 0.05) and d.t[0] == 0.0 and d.n_samples == 201
    # Linear position / SLERP orientation between samples ≤ ~30 ms apart: close to the true motion.
    truth = tr.pose7[::10]
    assert np.abs(d.pose7[:, :3] - truth[:, :3]).max() < 2e-3
    assert np.abs(np.abs(np.sum(d.pose7[:, 3:] * truth[:, 3:], axis=1)) - 1).max() < 1e-5
    with pytest.raises(ValueError, match="below the target 20 Hz"):
        downsample(constant_twist_trial(n=50, rate=10.0), 20.0)


def test_object_twists_recover_a_constant_twist():
    T = pose7_to_matrix(constant_twist_trial(n=101).pose7)
    xi = object_twists(T, 1 / RATE)
    assert xi.shape == (100, 6)
    np.testing.assert_allclose(xi, np.broadcast_to(XI, xi.shape), atol=1e-10)


# --------------------------------------------------------------------------- windows


def test_constant_twist_gives_constant_twists_in_every_window():
    T0 = pose7_to_matrix(
        np.array([2.0, -1.0, 0.8, *Rotation.from_rotvec([0.1, -0.2, 1.0]).as_quat()])
    )
    tr = constant_twist_trial(n=3001, T0=T0)  # 15 s at 200 Hz
    path = np.column_stack([np.linspace(-10, 10, 201), np.zeros(201)])
    ws = build_windows([tr], {"lab": path})
    assert len(ws) == 301 - 60 - 20
    xi32 = XI.astype(np.float32)
    np.testing.assert_allclose(
        ws.state[..., 7:], np.broadcast_to(xi32, ws.state[..., 7:].shape), atol=1e-5
    )
    np.testing.assert_allclose(ws.future, np.broadcast_to(xi32, ws.future.shape), atol=1e-5)
    # With a constant body twist the relative poses T_cur^-1 T_k = exp((k - t) Δt ξ) are the same in
    # every window.
    expected = matrix_to_pose7(se3_exp((np.arange(-59, 1)[:, None]) * XI / 20.0))
    expected[:, 3:] = quat_make_continuous(expected[::-1, 3:])[::-1]
    np.testing.assert_allclose(
        ws.state[:, :, :7], np.broadcast_to(expected, (len(ws), 60, 7)), atol=1e-5
    )


def test_state_and_path_frames_round_trip():
    tr = arc_trial("a", n=1601, noise=0.002)
    ref = reference_path_from_trials([tr])
    cfg = WindowConfig(history=20, horizon=10, stride=7)
    ws = build_windows([tr], {"lab": ref}, cfg)
    d = downsample(tr, 20.0)
    T_world = pose7_to_matrix(d.pose7)
    for i in range(len(ws)):
        t = int(ws.t_index[i])
        T_cur = T_world[t]
        # Current pose is the identity; T_cur @ (T_cur^-1 T_k) gives back the world poses.
        np.testing.assert_allclose(ws.state[i, -1, :7], [0, 0, 0, 0, 0, 0, 1], atol=1e-6)
        rel = pose7_to_matrix(ws.state[i, :, :7].astype(np.float64))
        np.testing.assert_allclose(T_cur @ rel, T_world[t - 19 : t + 1], atol=2e-5)
        q = ws.state[i, :, 3:7]
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # sign continuous
        # Path back to the world with the planar frame (x, y, yaw) of the current pose.
        yaw = np.arctan2(T_cur[1, 0], T_cur[0, 0])
        R2 = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        world = ws.path[i].astype(np.float64) @ R2.T + T_cur[:2, 3]
        expected = local_segments(
            ref, T_cur[None, :2, 3], cfg.path_points, cfg.path_spacing, cfg.path_behind
        )[0]
        np.testing.assert_allclose(world, expected, atol=2e-5)
        # The local path starts behind the object and runs forward (+x of the object frame).
        assert ws.path[i, 0, 0] < 0 and np.all(np.diff(ws.path[i, :, 0]) >= -1e-6)
    # Future twists are the twists of the next K steps.
    xi = object_twists(T_world, 0.05)
    t = int(ws.t_index[3])
    np.testing.assert_allclose(ws.future[3], xi[t : t + 10], atol=1e-6)
    np.testing.assert_allclose(ws.state[3, :, 7:], xi[t - 20 : t], atol=1e-6)


def test_online_inputs_match_training_windows():
    tr = arc_trial("a", n=1601)
    ref = reference_path_from_trials([tr])
    cfg = WindowConfig()
    ws = build_windows([tr], {"lab": ref}, cfg)
    T_world = pose7_to_matrix(downsample(tr, 20.0).pose7)
    xi = object_twists(T_world, 0.05)
    i = 17
    t = int(ws.t_index[i])
    state, path = make_model_inputs(T_world[t - 59 : t + 1], xi[t - 60 : t], ref)
    assert state.shape == (60, STATE_DIM) and path.shape == (30, 2)
    assert state.dtype == np.float32 and path.dtype == np.float32
    # Same code path; only the matrix -> quaternion round trip of the online input differs (1e-16).
    np.testing.assert_allclose(state, ws.state[i], rtol=0, atol=1e-6)
    np.testing.assert_allclose(path, ws.path[i], rtol=0, atol=1e-6)
    state2, path2 = make_model_inputs_from_poses(T_world[t - 60 : t + 1], ref, cfg)
    np.testing.assert_allclose(state2, ws.state[i], rtol=0, atol=1e-6)
    np.testing.assert_allclose(path2, ws.path[i], rtol=0, atol=1e-6)
    # The quaternion signs of the input (q and -q, anywhere in the window) do not matter.
    pose = downsample(tr, 20.0).pose7[t - 59 : t + 1].copy()
    base, _ = model_inputs_batch(pose[None], xi[None, t - 60 : t], ref)
    pose[::3, 3:] *= -1.0
    pose[-1, 3:] *= -1.0
    flipped, _ = model_inputs_batch(pose[None], xi[None, t - 60 : t], ref)
    np.testing.assert_allclose(flipped, base, rtol=0, atol=1e-7)
    with pytest.raises(ValueError, match="expected the last history"):
        make_model_inputs_from_poses(T_world[:10], ref, cfg)


@pytest.mark.parametrize("n, stride", [(3001, 1), (3001, 4), (1631, 3), (801, 1)])
def test_window_counts(n, stride):
    tr = constant_twist_trial(n=n)
    path = np.column_stack([np.linspace(0, 30, 301), np.zeros(301)])
    cfg = WindowConfig(stride=stride)
    ws = build_windows([tr], {"lab": path}, cfg)
    n20 = (n - 1) // 10 + 1
    expected = (n20 - 1 - 20 - 60) // stride + 1
    assert len(ws) == expected
    np.testing.assert_array_equal(ws.t_index, 60 + stride * np.arange(expected))
    assert ws.t_index[-1] + 20 <= n20 - 1
    assert (
        ws.state.shape == (expected, 60, 13)
        and ws.path.shape == (expected, 30, 2)
        and ws.future.shape == (expected, 20, 6)
    )


def test_short_trials_are_skipped():
    path = np.column_stack([np.linspace(0, 30, 301), np.zeros(301)])
    short = constant_twist_trial("short", n=801)  # 81 samples at 20 Hz: exactly one window
    shorter = constant_twist_trial("shorter", n=791)
    ws = build_windows([short, shorter], {"lab": path})
    assert len(ws) == 1 and set(ws.trial_id) == {"short"}
    empty = build_windows([shorter], {"lab": path})
    assert len(empty) == 0 and empty.state.shape == (0, 60, 13)
    with pytest.raises(ValueError, match="no reference path for layout 'lab'"):
        build_windows([short], {"other": path})


def test_split_by_pair_is_disjoint_and_75_25():
    path = np.column_stack([np.linspace(-30, 30, 601), np.zeros(601)])
    trials = [
        constant_twist_trial(f"p{p}_t{k}", n=1001 + 100 * k, pair=f"pair{p:02d}")
        for p in range(8)
        for k in range(2)
    ]
    ws = build_windows(trials, {"lab": path})
    train, val = ws.split_by_pair(0.75, seed=0)
    assert len(train.pairs()) == 6 and len(val.pairs()) == 2
    assert not set(train.pairs()) & set(val.pairs())
    assert len(train) + len(val) == len(ws)
    assert set(train.trial_id) | set(val.trial_id) == {t.trial_id for t in trials}
    # Deterministic for a seed, different across seeds (for some seed).
    assert train.pairs() == ws.split_by_pair(0.75, seed=0)[0].pairs()
    assert any(ws.split_by_pair(0.75, seed=s)[0].pairs() != train.pairs() for s in range(1, 6))
    with pytest.raises(ValueError, match="cannot split by pair"):
        ws.subset(ws.pair == "pair00").split_by_pair()


def test_window_set_save_load(tmp_path):
    path = np.column_stack([np.linspace(0, 30, 301), np.zeros(301)])
    ws = build_windows(
        [constant_twist_trial(n=1001)], {"lab": path}, WindowConfig(history=10, horizon=5)
    )
    ws.save(tmp_path / "w.npz")
    back = WindowSet.load(tmp_path / "w.npz")
    assert back.cfg == ws.cfg
    for k in ("state", "path", "future", "trial_id", "pair", "t_index"):
        np.testing.assert_array_equal(getattr(back, k), getattr(ws, k))


# --------------------------------------------------------------------------- reference path


def test_reference_path_is_the_average_of_demonstrations():
    # Paths 0.15 m inside and outside a 3 m arc, one of them driven backwards, plus jitter while
    # standing still at the start: the average is the 3 m arc.
    inner = arc_trial("in", offset=-0.15, noise=0.001, seed=1)
    outer = arc_trial("out", offset=0.15, noise=0.001, seed=2)
    outer = Trial("out", outer.t, outer.pose7[::-1].copy(), outer.meta)
    still = np.repeat(inner.pose7[:1], 400, axis=0)
    still[:, :2] += np.random.default_rng(3).normal(0, 0.002, (400, 2))
    inner = Trial(
        "in", np.arange(400 + inner.n_samples) * 0.005, np.vstack([still, inner.pose7]), inner.meta
    )
    ref = reference_path_from_trials([inner, outer], spacing=0.1)
    radius = np.linalg.norm(ref, axis=1)
    assert np.abs(radius - 3.0).max() < 0.01
    steps = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    assert np.allclose(steps[:-1], 0.1, atol=1e-3) and steps[-1] <= 0.1 + 1e-9
    np.testing.assert_allclose(ref[0], [3.0, 0.0], atol=0.01)  # the first trial's direction
    np.testing.assert_allclose(ref[-1], [0.0, 3.0], atol=0.01)
    assert ref.shape[0] == int(np.ceil(3.0 * np.pi / 2 / 0.1)) + 1
    by_layout = reference_paths_by_layout([inner, outer])
    assert list(by_layout) == ["lab"]
    np.testing.assert_allclose(by_layout["lab"], ref)


def test_build_windows_on_a_dataset_sized_input():
    """~100 trials x 15 s at 200 Hz: a fifth of the paper-scale dataset in one call (its speed is
    a benchmark's business, not this test's)."""
    path = np.column_stack([np.linspace(-10, 40, 501), np.zeros(501)])
    trials = [constant_twist_trial(f"t{i}", n=3001, pair=f"pair{i % 10}") for i in range(100)]
    ws = build_windows(trials, {"lab": path})
    assert len(ws) == 100 * 221


# ----------------------------------------------------------------- online tokens, bit for bit
#
# The reference: the token building as it was before the online path skipped repeated checks and
# SciPy's per-call `Rotation` objects (written out from that version: SciPy for every rotation
# conversion, `np.cross`, a fresh `Polyline` per call). The study's records are compared bit for
# bit, so the online tokens must be exactly these.


def _reference_twists(T: np.ndarray, dt: float) -> np.ndarray:
    from proact.geometry import lie

    R, p = T[:, :3, :3], T[:, :3, 3]
    Rt_k = np.swapaxes(R[:-1], -1, -2)
    R_rel = np.matmul(Rt_k, R[1:])
    p_rel = np.matmul(Rt_k, (p[1:] - p[:-1])[..., None])[..., 0]
    omega = Rotation.from_matrix(R_rel).as_rotvec()
    theta = np.linalg.norm(omega, axis=-1, keepdims=True)
    c = lie._log_coeff(theta)
    dot = np.sum(omega * p_rel, axis=-1, keepdims=True)
    v = p_rel - 0.5 * np.cross(omega, p_rel) + c * (omega * dot - theta**2 * p_rel)
    return np.concatenate([v, omega], axis=-1) / float(dt)


def _reference_batch(pose, xi, reference_path, path_points=30, spacing=0.1, behind=0.5):
    q = pose[..., 3:] / np.linalg.norm(pose[..., 3:], axis=-1, keepdims=True)
    R_cur = Rotation.from_quat(q[:, -1]).as_matrix()
    p_rel = np.matmul(pose[..., :3] - pose[:, -1:, :3], R_cur)
    a, b = q[:, -1:] * np.array([-1.0, -1.0, -1.0, 1.0]), q
    v = a[..., 3:] * b[..., :3] + b[..., 3:] * a[..., :3] + np.cross(a[..., :3], b[..., :3])
    w = a[..., 3:] * b[..., 3:] - np.sum(a[..., :3] * b[..., :3], axis=-1, keepdims=True)
    q_rel = quat_make_continuous(np.concatenate([v, w], axis=-1)[:, ::-1])[:, ::-1]
    q_rel *= np.where(q_rel[:, -1:, 3:] < 0, -1.0, 1.0)
    state = np.concatenate([p_rel, q_rel, xi], axis=-1).astype(np.float32)
    p_xy = pose[:, -1, :2]
    seg = local_segments(np.array(reference_path), p_xy, path_points, spacing, behind=behind)
    yaw = np.arctan2(R_cur[..., 1, 0], R_cur[..., 0, 0])
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    d = seg - p_xy[:, None, :]
    path = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    return state, path.astype(np.float32)


def _reference_from_poses(T: np.ndarray, reference_path: np.ndarray, rate_hz=20.0):
    xi = _reference_twists(T, 1.0 / rate_hz)
    q = Rotation.from_matrix(T[1:, :3, :3]).as_quat(canonical=True)
    pose = np.concatenate([T[1:, :3, 3], q], axis=-1)
    state, path = _reference_batch(pose[None], xi[None], reference_path)
    return state[0], path[0]


def _bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """Same shape, dtype and bits (signed zeros included)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _random_histories(rng, n_hist, T=61):
    """Pose histories (T, 4, 4) of every kind the loop sees: planar carrying at walking speed,
    standing still (steps of exactly zero rotation), tiny jitter, full 3-D tumbling, sign flips."""
    out = []
    for i in range(n_hist):
        kind = i % 4
        if kind == 0:  # planar, yaw rates up to 1.5 rad/s, speed up to 1.2 m/s at 20 Hz
            yaw = np.cumsum(rng.uniform(-0.075, 0.075, T)) + rng.uniform(-np.pi, np.pi)
            xy = np.cumsum(rng.uniform(-0.06, 0.06, (T, 2)), axis=0) + rng.uniform(-5, 5, 2)
            rot = Rotation.from_euler("z", yaw[:, None])
            pos = np.column_stack([xy, np.full(T, 0.8)])
            if rng.random() < 0.5:  # a still stretch: identical poses
                k = int(rng.integers(0, T - 10))
                yaw[k : k + 10] = yaw[k]
                pos[k : k + 10] = pos[k]
                rot = Rotation.from_euler("z", yaw[:, None])
        elif kind == 1:  # mocap-like jitter around a fixed pose
            base = Rotation.random(random_state=rng)
            rot = base * Rotation.from_rotvec(rng.normal(scale=1e-4, size=(T, 3)))
            pos = rng.normal(scale=1e-4, size=(T, 3)) + 1.0
        elif kind == 2:  # tumbling
            rv = rng.normal(scale=rng.uniform(0.01, 1.0), size=(T, 3))
            rot = Rotation.from_rotvec(rng.normal(size=3)) * Rotation.concatenate(
                [Rotation.from_rotvec(np.sum(rv[: j + 1], axis=0)) for j in range(T)]
            )
            pos = np.cumsum(rng.normal(scale=0.05, size=(T, 3)), axis=0)
        else:  # fully random orientations (large steps, cases of every kind in Markley's choice)
            rot = Rotation.random(T, random_state=rng)
            pos = rng.normal(scale=3.0, size=(T, 3))
        Tm = np.tile(np.eye(4), (T, 1, 1))
        Tm[:, :3, :3] = rot.as_matrix()
        Tm[:, :3, 3] = pos
        out.append(Tm)
    return out


def test_online_tokens_bit_identical_to_reference_on_random_histories():
    rng = np.random.default_rng(1234)
    t = np.linspace(0.0, 1.0, 80)
    paths = [
        np.column_stack([10 * t - 5, np.zeros_like(t)]),
        np.column_stack([5 * np.cos(3 * t), 5 * np.sin(3 * t)]),
    ]
    cfg = WindowConfig()
    mismatches = []
    for i, T in enumerate(_random_histories(rng, 400)):
        ref = paths[i % 2]
        want = _reference_from_poses(T, ref)
        got = make_model_inputs_from_poses(T, ref, cfg)
        hist = make_model_inputs(T[1:], object_twists(T, 0.05), ref)
        for name, g, w in (("state", got[0], want[0]), ("path", got[1], want[1])):
            if not _bits_equal(g, w):
                mismatches.append((i, name, "from_poses"))
        for name, g, w in (("state", hist[0], want[0]), ("path", hist[1], want[1])):
            if not _bits_equal(g, w):
                mismatches.append((i, name, "make_model_inputs"))
    assert mismatches == []


def test_online_tokens_bit_identical_to_reference_on_recorded_trials():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "data" / "default"
    if not (root / "dataset.json").is_file():
        pytest.skip("data/default (git-ignored, generated locally) is absent")
    from proact.data.trial import open_dataset

    ds = open_dataset(root)
    paths = reference_paths_by_layout(ds)
    cfg = WindowConfig()
    ids = ds.trial_ids()
    checked = 0
    for trial_id in ids[:: max(1, len(ids) // 4)][:4]:
        tr = ds.trial(trial_id)
        ref = paths[str(tr.meta["layout"])]
        T_all = pose7_to_matrix(downsample(tr, cfg.rate_hz).pose7)
        for t in range(cfg.history, T_all.shape[0], 2):
            T = T_all[t - cfg.history : t + 1]
            want = _reference_from_poses(T, ref)
            got = make_model_inputs_from_poses(T, ref, cfg)
            assert _bits_equal(got[0], want[0]) and _bits_equal(got[1], want[1]), (trial_id, t)
            checked += 1
    assert checked > 100


def test_training_windows_bit_identical_to_reference():
    """`build_windows` (the batch path of the same token code) gives the reference's bits."""
    tr = arc_trial("a", n=1601, noise=0.002)
    ref = reference_path_from_trials([tr])
    cfg = WindowConfig()
    ws = build_windows([tr], {"lab": ref}, cfg)
    low = downsample(tr, cfg.rate_hz)
    xi = _reference_twists(pose7_to_matrix(low.pose7), 1.0 / cfg.rate_hz)
    cur = ws.t_index
    hist = cur[:, None] + np.arange(-cfg.history + 1, 1)[None, :]
    state, path = _reference_batch(low.pose7[hist], xi[hist - 1], ref)
    assert _bits_equal(ws.state, state) and _bits_equal(ws.path, path)
    fut = cur[:, None] + np.arange(cfg.horizon)[None, :]
    assert _bits_equal(ws.future, xi[fut].astype(np.float32))


def test_reference_path_refilled_in_place_is_seen():
    """The cached polyline of the last reference path is reused only while the values match."""
    T = _random_histories(np.random.default_rng(5), 1)[0]
    ref = np.column_stack([np.linspace(-5, 5, 50), np.zeros(50)])
    _, path_a = make_model_inputs_from_poses(T, ref)
    ref[:, 1] = 0.5  # same array object, new values
    _, path_b = make_model_inputs_from_poses(T, ref)
    assert _bits_equal(path_b, _reference_from_poses(T, ref)[1])
    assert not np.array_equal(path_a, path_b)


def test_shifted_histories_checked_and_bit_identical():
    """The 20 Hz loop's case: each update the history shifts by one pose. Only the new pose is
    checked again; the tokens stay the reference's and a bad new pose still raises."""
    rng = np.random.default_rng(7)
    n, T = 200, 61
    yaw = np.cumsum(rng.uniform(-0.07, 0.07, n))
    traj = np.tile(np.eye(4), (n, 1, 1))
    traj[:, :3, :3] = Rotation.from_euler("z", yaw[:, None]).as_matrix()
    traj[:, :2, 3] = np.cumsum(rng.uniform(-0.05, 0.06, (n, 2)), axis=0)
    ref = np.column_stack([np.linspace(-5, 10, 120), np.linspace(-2, 6, 120)])
    xi_all = object_twists(traj, 0.05)
    for t in range(T - 1, n):
        window = traj[t - T + 1 : t + 1]
        want = _reference_from_poses(window, ref)
        got = make_model_inputs_from_poses(window, ref)
        hist = make_model_inputs(window[1:], xi_all[t - T + 1 : t], ref)
        assert _bits_equal(got[0], want[0]) and _bits_equal(got[1], want[1]), t
        assert _bits_equal(hist[0], want[0]) and _bits_equal(hist[1], want[1]), t
    bad = np.concatenate([traj[n - T + 1 :], traj[-1:]])
    bad[-1, :3, :3] *= 1.01  # not a rotation
    with pytest.raises(ValueError, match="T_seq: rotation block"):
        make_model_inputs_from_poses(bad, ref)
    with pytest.raises(ValueError, match="T: rotation block"):
        make_model_inputs(bad[1:], xi_all[-T + 1 :], ref)
    nan = np.concatenate([traj[n - T + 1 :], traj[-1:]])
    nan[-1, 0, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        make_model_inputs_from_poses(nan, ref)
