"""Pictures of a trial: a top-down PNG and an animated GIF (matplotlib + Pillow), and optional
MuJoCo offscreen renders.

`load_show_data` reads either kind of trial file:

- an **episode log** (`proact.sim.trial_log`): the workspace, the person's route, the object, the
  robot base and arm, and the person are all in the file;
- a **dyad trial** from a dataset (`proact.data.trial`, object pose only): the layout comes from
  ``layout`` (a workspace file or a built-in name), else from the dataset's ``layouts/`` folder
  next to ``trials/``, else from the built-in layout of that name; the carriers' body centres are
  reconstructed from the object pose as the dyads compute them (default reach 0.35 m, radius
  0.22 m).

`plot_top_down` draws walls and obstacles, the reference path, start and goal, object footprints
over time (coloured by time), robot base footprints with the arm's reach to the cup, the person's
body circles and the events (collision, grasp loss). `write_png` / `write_gif` save them
atomically; `render_mujoco` renders the MuJoCo scene of an episode log from above where a GL
backend is installed (``MUJOCO_GL=egl`` or ``osmesa``).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.errors import InputError
from proact.io_atomic import atomic_path

__all__ = [
    "EVENT_STYLE",
    "ShowData",
    "draw_layout",
    "footprint_corners",
    "load_show_data",
    "plot_top_down",
    "pose7_yaw",
    "rectangle_corners",
    "render_mujoco",
    "show_trial",
    "write_gif",
    "write_png",
]

DEFAULT_REACH = 0.35  # m, `PersonParams.arm_reach` default: body centre from the grip
DEFAULT_BODY_RADIUS = 0.22  # m
MAX_GIF_FRAMES = 120
EVENT_STYLE = {
    "collision": ("x", "tab:red"),
    "grasp_loss": ("D", "tab:purple"),
    "goal": ("*", "tab:green"),
}


@dataclass
class ShowData:
    """What the pictures need, in the world frame (m, rad).

    ``robot_base`` (N, 3) ``(x, y, yaw)`` and ``ee_xy`` (N, 2) are None for a dyad trial;
    ``persons`` is a list of ``(label, (N, 2) body centres, radius)``.
    """

    kind: str
    trial_id: str
    t: NDArray[np.float64]
    pose7: NDArray[np.float64]
    object_size: tuple[float, float] | None
    workspace: Any = None
    reference: NDArray[np.float64] | None = None
    robot_base: NDArray[np.float64] | None = None
    robot_footprint: NDArray[np.float64] | None = None
    ee_xy: NDArray[np.float64] | None = None
    persons: list[tuple[str, NDArray[np.float64], float]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    title: str = ""
    source: Path | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def pose7_yaw(pose7: NDArray[np.float64]) -> NDArray[np.float64]:
    """Yaw (rad) of each pose [x, y, z, qx, qy, qz, qw] in a (N, 7) array."""
    qx, qy, qz, qw = pose7[:, 3], pose7[:, 4], pose7[:, 5], pose7[:, 6]
    return np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


def _resolve_layout(path: Path, name: str, layout: str | Path | None) -> Any:
    from proact.workspace import builtin_workspace, list_builtin_workspaces, load_workspace

    if layout is not None:
        candidate = Path(layout)
        if candidate.is_file():
            return load_workspace(candidate)
        if str(layout) in list_builtin_workspaces():
            return builtin_workspace(str(layout))
        raise FileNotFoundError(
            f"--layout {layout!s}: neither a workspace file nor a built-in layout "
            f"({', '.join(list_builtin_workspaces())})"
        )
    if path.parent.name == "trials":
        candidate = path.parent.parent / "layouts" / f"{name}.yaml"
        if candidate.is_file():
            return load_workspace(candidate)
    if name in list_builtin_workspaces():
        return builtin_workspace(name)
    return None


def _carrier_centres(
    pose7: NDArray[np.float64], grip: tuple[float, float, float], end: str, reach: float
) -> NDArray[np.float64]:
    """Body centres (N, 2) of the carrier at `end` (`proact.sim.placement.carrier_body_centre`)."""
    from scipy.spatial.transform import Rotation

    from proact.sim.placement import carrier_body_centre

    R = Rotation.from_quat(pose7[:, 3:]).as_matrix()
    g = pose7[:, :2] + (R @ np.asarray(grip, dtype=float))[:, :2]
    xaxis = R[:, :2, 0] / np.maximum(np.linalg.norm(R[:, :2, 0], axis=1, keepdims=True), 1e-12)
    return np.array(
        [
            carrier_body_centre(gx, gy, ux, uy, end, reach)
            for (gx, gy), (ux, uy) in zip(g.tolist(), xaxis.tolist(), strict=True)
        ]
    )


def load_show_data(path: str | Path, layout: str | Path | None = None) -> ShowData:
    """Read an episode log or a dyad trial file for the pictures (see the module docstring)."""
    from proact.sim.trial_log import is_episode_log, read_trial_log

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: trial file not found")
    if is_episode_log(path):
        log = read_trial_log(path)
        m = log.meta
        ws = (
            log.workspace()
            if layout is None
            else _resolve_layout(path, str(m.get("layout", "")), layout)
        )
        person = m.get("person", {})
        size = m.get("object", {}).get("size")
        events = log.events
        return ShowData(
            kind="episode",
            trial_id=log.trial_id,
            t=log.t,
            pose7=log.pose7,
            object_size=(float(size[0]), float(size[1])) if size else None,
            workspace=ws,
            reference=np.asarray(m["reference_route"], dtype=float)
            if m.get("reference_route")
            else None,
            robot_base=log.group("base_pose"),
            robot_footprint=np.asarray(m["robot_footprint_base"], dtype=float)
            if m.get("robot_footprint_base")
            else None,
            ee_xy=log.group("ee_pose7")[:, :2],
            persons=[
                (
                    str(person.get("person_id", "person")),
                    log.group("person_xy"),
                    float(person.get("body_radius", DEFAULT_BODY_RADIUS)),
                )
            ],
            events=events,
            title=(
                f"{log.trial_id}: {m.get('layout')}, {m.get('configuration')}, controller "
                f"{m.get('controller') or '-'}, {m.get('termination') or 'running'} "
                f"at {log.t[-1]:.1f} s"
            ),
            source=path,
            meta=m,
        )
    from proact.data.trial import read_trial
    from proact.sim.objects import object_preset

    trial = read_trial(path)
    m = trial.meta
    ws = _resolve_layout(path, str(m["layout"]), layout)
    try:
        obj = object_preset(str(m["object"]))
    except ValueError:
        obj = None
    persons: list[tuple[str, NDArray[np.float64], float]] = []
    if obj is not None:
        ids = list(m.get("persons", []))
        roles = m.get("roles", {})
        # the leader holds end A unless the roles say otherwise (proact.sim.dyad's default)
        leader = next((p for p in ids if roles.get(p) == "leader"), ids[0] if ids else "A")
        for end, label in (("A", leader), ("B", next((p for p in ids if p != leader), "B"))):
            persons.append(
                (
                    str(label),
                    _carrier_centres(trial.pose7, obj.grip_offset(end), end, DEFAULT_REACH),
                    DEFAULT_BODY_RADIUS,
                )
            )
    ref = None
    if ws is not None and ws.reference_path is not None:
        ref = np.asarray(ws.reference_path, dtype=float)
    return ShowData(
        kind="dyad",
        trial_id=trial.trial_id,
        t=trial.t,
        pose7=trial.pose7,
        object_size=(obj.size[0], obj.size[1]) if obj is not None else None,
        workspace=ws,
        reference=ref,
        persons=persons,
        events=[e for e in m.get("events", []) if isinstance(e, dict)],
        title=(
            f"{trial.trial_id}: {m['layout']}, {m['behaviour']}, {m['object']}, "
            f"{trial.duration_s:.1f} s"
        ),
        source=path,
        meta=m,
    )


# --------------------------------------------------------------------------------- drawing


def rectangle_corners(
    x: float, y: float, yaw: float, size: tuple[float, float]
) -> NDArray[np.float64]:
    """World corners (4, 2) of a rectangle of `size` (m) centred at (x, y) and turned by `yaw`."""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return corners @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def footprint_corners(
    base: NDArray[np.float64], outline: NDArray[np.float64]
) -> NDArray[np.float64]:
    """A base-frame outline (M, 2) placed at the base pose (x, y, yaw) in the world."""
    c, s = math.cos(base[2]), math.sin(base[2])
    return outline @ np.array([[c, s], [-s, c]]) + base[:2]


def draw_layout(ax: Any, data: ShowData) -> None:
    """Walls, obstacles, reference path, start and goal of `data`'s workspace on a top-down axis."""
    from matplotlib.patches import Polygon as MplPolygon

    ws = data.workspace
    if ws is not None:
        for obs in ws.obstacles:
            ax.add_patch(
                MplPolygon(
                    np.asarray(obs), closed=True, facecolor="0.85", edgecolor="none", zorder=0
                )
            )
        for (x0, y0), (x1, y1) in np.asarray(ws.walls):
            ax.plot([x0, x1], [y0, y1], color="0.15", lw=2.0, solid_capstyle="round", zorder=1)
        for pose, label in ((ws.start, "start"), (ws.goal, "goal")):
            ax.plot(pose.x, pose.y, marker="X", ms=12, color="tab:red", mec="white", zorder=5)
            ax.annotate(
                label,
                (pose.x, pose.y),
                textcoords="offset points",
                xytext=(6, 6),
                fontsize=8,
                color="tab:red",
            )
        xmin, ymin, xmax, ymax = ws.bounds
    else:
        xy = data.pose7[:, :2]
        (xmin, ymin), (xmax, ymax) = xy.min(axis=0) - 1.0, xy.max(axis=0) + 1.0
    if data.reference is not None:
        ax.plot(
            data.reference[:, 0],
            data.reference[:, 1],
            ls="--",
            color="0.4",
            lw=1.0,
            label="reference path",
            zorder=2,
        )
    pad = 0.3
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _sample_indices(t: NDArray[np.float64], n: int) -> NDArray[np.int64]:
    """`n` indices evenly spaced in time (first and last included)."""
    if len(t) <= n:
        return np.arange(len(t))
    return np.unique(np.searchsorted(t, np.linspace(t[0], t[-1], n)).clip(0, len(t) - 1))


def plot_top_down(data: ShowData, n_footprints: int = 20) -> Any:
    """The top-down figure (a matplotlib `Figure`, no pyplot state)."""
    from matplotlib import cm
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as MplPolygon

    fig = Figure(figsize=(7.5, 7.0), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    draw_layout(ax, data)
    t, pose = data.t, data.pose7
    yaw = pose7_yaw(pose)
    norm = Normalize(vmin=float(t[0]), vmax=float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)
    cmap = cm.viridis
    ax.plot(pose[:, 0], pose[:, 1], color="tab:blue", lw=1.2, label="object centre", zorder=3)
    idx = _sample_indices(t, n_footprints)
    for k in idx:
        colour = cmap(norm(t[k]))
        if data.object_size is not None:
            ax.add_patch(
                MplPolygon(
                    rectangle_corners(pose[k, 0], pose[k, 1], yaw[k], data.object_size),
                    closed=True,
                    facecolor=(*colour[:3], 0.25),
                    edgecolor=colour,
                    lw=0.8,
                    zorder=3,
                )
            )
        if data.robot_base is not None and data.robot_footprint is not None:
            ax.add_patch(
                MplPolygon(
                    footprint_corners(data.robot_base[k], data.robot_footprint),
                    closed=True,
                    facecolor="none",
                    edgecolor=(*colour[:3], 0.7),
                    lw=0.8,
                    ls="-",
                    zorder=2,
                )
            )
            if data.ee_xy is not None:
                ax.plot(
                    [data.robot_base[k, 0], data.ee_xy[k, 0]],
                    [data.robot_base[k, 1], data.ee_xy[k, 1]],
                    color=(*colour[:3], 0.6),
                    lw=0.8,
                    zorder=2,
                )
        for _, xy, radius in data.persons:
            ax.add_patch(
                Circle(
                    xy[k], radius, facecolor="none", edgecolor=(*colour[:3], 0.7), lw=0.8, zorder=3
                )
            )
    if data.robot_base is not None:
        ax.plot(
            data.robot_base[:, 0],
            data.robot_base[:, 1],
            color="tab:orange",
            lw=1.0,
            label="robot base",
            zorder=3,
        )
    for label, xy, _ in data.persons:
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color="tab:brown",
            lw=0.8,
            ls=":",
            label="person" if label == "person" else f"person {label}",
            zorder=3,
        )
    seen: set[str] = set()
    for e in data.events:
        kind = e.get("kind")
        if kind not in EVENT_STYLE:
            continue
        k = int(np.clip(np.searchsorted(t, float(e.get("t", 0.0))), 0, len(t) - 1))
        marker, colour = EVENT_STYLE[kind]
        ax.plot(
            pose[k, 0],
            pose[k, 1],
            marker=marker,
            ms=11,
            color=colour,
            mec="black",
            ls="none",
            label=kind if kind not in seen else None,
            zorder=6,
        )
        seen.add(kind)
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, fraction=0.04, pad=0.02, label="t (s)")
    ax.legend(loc="best", fontsize=7, framealpha=0.8)
    ax.set_title(data.title, fontsize=9)
    fig.tight_layout()
    return fig


def write_png(data: ShowData, out: str | Path, n_footprints: int = 20) -> Path:
    """Save the top-down figure as PNG (atomically); returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    out = Path(out)
    fig = plot_top_down(data, n_footprints)
    FigureCanvasAgg(fig)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    return out


def write_gif(
    data: ShowData,
    out: str | Path,
    fps: float = 10.0,
    max_frames: int = MAX_GIF_FRAMES,
    dpi: int = 70,
) -> Path:
    """Save an animation of the trial as GIF (atomically): the object, robot and person moving
    over the static layout, a trail of the object centre. Frames are evenly spaced in time, at
    most `max_frames`; played at `fps`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as MplPolygon
    from PIL import Image

    if not (fps > 0 and max_frames >= 1):
        raise InputError(f"fps must be > 0 and max_frames >= 1, got {fps!r}, {max_frames!r}")
    out = Path(out)
    t, pose = data.t, data.pose7
    yaw = pose7_yaw(pose)
    n_frames = int(min(max_frames, max(1, math.ceil((t[-1] - t[0]) * fps) + 1)))
    idx = _sample_indices(t, n_frames)
    fig = Figure(figsize=(6.0, 5.6), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    draw_layout(ax, data)
    (trail,) = ax.plot([], [], color="tab:blue", lw=1.0, zorder=3)
    obj_patch = MplPolygon(
        np.zeros((4, 2)),
        closed=True,
        facecolor=(0.2, 0.45, 0.8, 0.5),
        edgecolor="tab:blue",
        zorder=4,
    )
    ax.add_patch(obj_patch)
    robot_patch = None
    arm_line = None
    if data.robot_base is not None and data.robot_footprint is not None:
        robot_patch = MplPolygon(
            np.zeros((len(data.robot_footprint), 2)),
            closed=True,
            facecolor=(1.0, 0.6, 0.1, 0.4),
            edgecolor="tab:orange",
            zorder=4,
        )
        ax.add_patch(robot_patch)
        (arm_line,) = ax.plot([], [], color="tab:orange", lw=2.0, zorder=4)
    person_patches = []
    for _, xy, radius in data.persons:
        c = Circle(
            (0.0, 0.0), radius, facecolor=(0.6, 0.4, 0.2, 0.4), edgecolor="tab:brown", zorder=4
        )
        ax.add_patch(c)
        person_patches.append((c, xy))
    title = ax.set_title("", fontsize=9)
    frames = []
    robot_base, robot_footprint = data.robot_base, data.robot_footprint
    for k in idx:
        trail.set_data(pose[: k + 1, 0], pose[: k + 1, 1])
        if data.object_size is not None:
            obj_patch.set_xy(rectangle_corners(pose[k, 0], pose[k, 1], yaw[k], data.object_size))
        if robot_patch is not None and robot_base is not None and robot_footprint is not None:
            robot_patch.set_xy(footprint_corners(robot_base[k], robot_footprint))
            if arm_line is not None and data.ee_xy is not None:
                arm_line.set_data(
                    [robot_base[k, 0], data.ee_xy[k, 0]],
                    [robot_base[k, 1], data.ee_xy[k, 1]],
                )
        for c, xy in person_patches:
            c.center = (float(xy[k, 0]), float(xy[k, 1]))
        title.set_text(f"{data.trial_id}  t = {t[k]:.2f} s")
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        frames.append(
            Image.fromarray(rgba[..., :3].copy()).convert(
                "P", palette=Image.Palette.ADAPTIVE, colors=128
            )
        )
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=round(1000.0 / fps),
        loop=0,
    )
    with atomic_path(out) as tmp:
        tmp.write_bytes(buf.getvalue())
    return out


# --------------------------------------------------------------------------------- MuJoCo render


def render_mujoco(
    data: ShowData, out: str | Path, width: int = 640, height: int = 560, at: float | None = None
) -> Path:
    """Render the MuJoCo scene of an episode log at time `at` (default the end) from above and
    save a PNG. Needs a GL backend (``MUJOCO_GL=egl`` or ``osmesa``); raises RuntimeError if
    there is none, ValueError for a dyad trial (no robot state in the file)."""
    import mujoco
    from PIL import Image

    from proact.sim.objects import preset_from_dict
    from proact.sim.robot_spec import U_JOINTS, add_robot, mj_name
    from proact.sim.scene import Scene, build_walls_spec
    from proact.sim.trial_log import read_trial_log

    if data.kind != "episode" or data.source is None:
        raise InputError(
            f"{data.trial_id}: MuJoCo rendering needs an episode log (robot state), not a dyad "
            "trial"
        )
    log = read_trial_log(data.source)
    m = log.meta
    obj = preset_from_dict(m["object"], source=f"{data.source}: metadata 'object'")
    walls = np.asarray(
        data.workspace.walls if data.workspace is not None else np.zeros((0, 2, 2)), dtype=float
    )
    spec = build_walls_spec(walls, obj)
    add_robot(spec)
    spec.visual.global_.offwidth = max(int(width), spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(int(height), spec.visual.global_.offheight)
    scene = Scene.from_spec(spec)
    k = len(log) - 1 if at is None else int(np.clip(np.searchsorted(log.t, at), 0, len(log) - 1))
    scene.set_object_pose(log.pose7[k])
    q = np.concatenate([log.group("q_arm")[k], log.group("base_pose")[k]])
    for name, value in zip(U_JOINTS, q, strict=True):
        scene.data.qpos[scene.model.joint(mj_name(name)).qposadr[0]] = value
    mujoco.mj_forward(scene.model, scene.data)
    try:
        renderer = mujoco.Renderer(scene.model, height=height, width=width)
    except Exception as exc:  # no GL context (mujoco raises several types)
        raise RuntimeError(
            f"MuJoCo offscreen rendering is not available ({type(exc).__name__}: {exc}); "
            "install a GL backend and set MUJOCO_GL=egl or MUJOCO_GL=osmesa"
        ) from None
    cam = mujoco.MjvCamera()
    if data.workspace is not None:
        xmin, ymin, xmax, ymax = data.workspace.bounds
    else:
        (xmin, ymin), (xmax, ymax) = log.pose7[:, :2].min(0) - 1, log.pose7[:, :2].max(0) + 1
    cam.lookat[:] = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
    cam.distance = (
        1.25
        * max(xmax - xmin, ymax - ymin)
        / (2 * math.tan(math.radians(scene.model.vis.global_.fovy / 2)))
    )
    cam.elevation = -90.0
    cam.azimuth = 90.0
    try:
        renderer.update_scene(scene.data, camera=cam)
        image = renderer.render()
    finally:
        renderer.close()
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    out = Path(out)
    with atomic_path(out) as tmp:
        tmp.write_bytes(buf.getvalue())
    return out


def show_trial(
    path: str | Path,
    out: str | Path | None = None,
    gif: bool = False,
    gif_out: str | Path | None = None,
    layout: str | Path | None = None,
    render: bool = False,
) -> list[Path]:
    """Write the PNG (default ``TRIAL.png`` next to the trial), optionally the GIF (default
    ``TRIAL.gif``) and a MuJoCo render (``TRIAL_render.png``); returns the paths written."""
    path = Path(path)
    data = load_show_data(path, layout)
    png = Path(out) if out is not None else path.with_suffix(".png")
    written = [write_png(data, png)]
    if gif:
        written.append(
            write_gif(data, Path(gif_out) if gif_out is not None else png.with_suffix(".gif"))
        )
    if render:
        written.append(render_mujoco(data, png.with_name(png.stem + "_render.png")))
    return written
