r"""One dyad demonstration: two simulated persons carry the object from start to goal.

`simulate_dyad` builds the scene (`proact.sim.scene`), puts the object at the workspace start at
carry height, gives both persons the same route (the layout's reference path or the planner's; see
`intent_route`), and steps:

- persons update at ``DEMONSTRATION_RATE_HZ`` (200 Hz, `proact.rates`); their summed wrench is
  held over ``PHYSICS_STEPS_PER_CONTROL`` physics steps of 1 ms
  (``mujoco.mj_step(m, d, nstep=5)``);
- the object pose is recorded at 200 Hz (the training data's mocap rate), then motion-capture
  noise is added: white position noise of ``MOCAP_POS_STD`` (0.5 mm) per axis and a white rotation
  noise of ``MOCAP_ROT_STD_DEG`` (0.1 deg) per axis, right-multiplied
  (:math:`R_{meas} = R \exp([\delta]_\times)`), quaternions normalised and sign continuous;
- events: ``motion_start`` (object speed first above 0.02 m/s), ``goal_reached`` (object centre
  within ``GOAL_TOLERANCE`` of the goal and slower than ``GOAL_SPEED``), ``collision`` (object-wall
  contact onset from MuJoCo, or a person's body circle reaching a wall, checked by geometry),
  ``timeout``. The run ends once the object has been slower than ``GOAL_SPEED`` for
  ``rest_after_s`` (default ``SETTLE_TIME``) after the goal was reached (the team stops with a
  small overshoot and return, "Limits of the model" in docs/person_model.md), or at ``max_time_s``
  after the persons' clock starts.
- rest padding (``rest_before_s``, ``rest_after_s``): motion capture runs before the team starts
  and after it stops, as in a real recording session. The persons' clock starts at
  ``t = rest_before_s`` of the recording (before it they hold the object and stand, as in their
  start delay), and the recording goes on ``rest_after_s`` after the goal, so a dataset's windows
  hold rest -> motion and motion -> rest transitions (`proact.sim.generate` pads by the model's
  history, ``REST_PADDING_S``).

Deterministic for a seed: all randomness (person noise, gait phases, mocap noise) comes from three
independent generators spawned from ``numpy.random.SeedSequence(seed)`` (leader, follower,
motion capture); MuJoCo itself is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from proact.events import Event
from proact.geometry.lie import quat_make_continuous
from proact.rates import DEMONSTRATION_RATE_HZ
from proact.sim import objects as _objects
from proact.sim.objects import ObjectPreset
from proact.sim.person import FRONT_REACH_FRACTION, Person
from proact.sim.person_params import Behaviour, PersonParams, apply_behaviour, behaviour_by_name
from proact.sim.route import Route
from proact.sim.scene import PHYSICS_TIMESTEP, Scene, build_scene_spec, circle_wall_clearance
from proact.workspace import NoRouteError, Workspace, plan_reference_path

__all__ = [
    "GOAL_SPEED",
    "GOAL_TOLERANCE",
    "MOCAP_POS_STD",
    "MOCAP_ROT_STD_DEG",
    "PHYSICS_STEPS_PER_CONTROL",
    "DyadResult",
    "PersonTrace",
    "add_mocap_noise",
    "intent_route",
    "simulate_dyad",
]

PHYSICS_STEPS_PER_CONTROL = 5  # x 1 ms
MOCAP_POS_STD = 0.0005  # m, per axis
MOCAP_ROT_STD_DEG = 0.1  # deg, per axis
GOAL_TOLERANCE = 0.15  # m
GOAL_SPEED = 0.05  # m/s
MOTION_SPEED = 0.02  # m/s, "first motion" threshold
SETTLE_TIME = 0.25  # s recorded after the goal is reached


@dataclass
class PersonTrace:
    """One person's recording at 200 Hz (N samples, aligned with `DyadResult.t`).

    ``body`` (N, 3): body centre x, y (m) and facing yaw (rad); ``wrench`` (N, 6): the wrench the
    hands apply to the object at the grip, world frame (N, N m); ``s_intent``/``v_intent`` (N,):
    the intent's progress (m) and speed (m/s).
    """

    person_id: str
    role: str
    end: str
    body: NDArray[np.float64]
    wrench: NDArray[np.float64]
    s_intent: NDArray[np.float64]
    v_intent: NDArray[np.float64]


@dataclass
class DyadResult:
    """A simulated dyad trial. ``pose7`` is the mocap-like measurement, ``pose7_true`` the
    simulation."""

    t: NDArray[np.float64]
    pose7: NDArray[np.float64]
    pose7_true: NDArray[np.float64]
    leader: PersonTrace
    follower: PersonTrace
    events: list[Event]
    outcome: str
    route: NDArray[np.float64]
    layout: str
    behaviour: str
    object_name: str
    seed: int
    rate_hz: float = DEMONSTRATION_RATE_HZ
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """Goal reached without any collision."""
        return self.outcome == "goal"

    def event_time(self, kind: str) -> float | None:
        for e in self.events:
            if e.kind == kind:
                return e.t
        return None

    @property
    def completion_time_s(self) -> float | None:
        """The paper's time to task completion: first motion to goal (s), or None."""
        t0, t1 = self.event_time("motion_start"), self.event_time("goal_reached")
        return None if t0 is None or t1 is None else t1 - t0

    def to_trial(self, trial_id: str, pair: str, split: str, **extra_meta: Any):  # -> Trial
        """The measured trajectory as a `proact.data.trial.Trial` with the contract's metadata."""
        from proact.data.trial import Trial

        meta: dict[str, Any] = {
            "pair": pair,
            "persons": [self.leader.person_id, self.follower.person_id],
            "layout": self.layout,
            "behaviour": self.behaviour,
            "object": self.object_name,
            "seed": int(self.seed),
            "rate_hz": float(self.rate_hz),
            "split": split,
            "source": "sim",
            "roles": {self.leader.person_id: "leader", self.follower.person_id: "follower"},
            "outcome": self.outcome,
            "completion_time_s": self.completion_time_s,
            "events": [e.to_dyad_dict() for e in self.events],
            "rest_before_s": float(self.info.get("rest_before_s", 0.0)),
            "rest_after_s": float(self.info.get("rest_after_s", SETTLE_TIME)),
        }
        meta.update(extra_meta)
        return Trial(trial_id=trial_id, t=self.t.copy(), pose7=self.pose7.copy(), meta=meta)


def intent_route(workspace: Workspace, behaviour: Behaviour) -> NDArray[np.float64]:
    """The route both persons intend: the layout's reference path, or the planner's.

    A behaviour with a ``clearance_margin`` (avoiding obstacles) plans a route with that much more
    hard clearance; where no such route exists (a tight passage), the planner's preferred clearance
    is raised by the margin instead (the band keeps farther from walls where there is room).
    """
    margin = behaviour.clearance_margin
    if margin <= 0:
        return np.asarray(workspace.reference_path_or_plan(), dtype=float)
    try:
        return plan_reference_path(workspace, clearance=workspace.clearance + margin)
    except NoRouteError:
        return plan_reference_path(
            workspace, preferred_clearance=workspace.clearance + 0.3 + margin
        )


def add_mocap_noise(pose7: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    """Motion-capture-like measurement of true poses ``(N, 7)`` (see the module docstring)."""
    n = pose7.shape[0]
    out = np.empty_like(pose7)
    out[:, :3] = pose7[:, :3] + rng.normal(0.0, MOCAP_POS_STD, size=(n, 3))
    delta = rng.normal(0.0, math.radians(MOCAP_ROT_STD_DEG), size=(n, 3))
    q = (Rotation.from_quat(pose7[:, 3:]) * Rotation.from_rotvec(delta)).as_quat()
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    out[:, 3:] = quat_make_continuous(q)
    return out


def simulate_dyad(
    workspace: Workspace,
    object_preset: ObjectPreset | str,
    leader: PersonParams,
    follower: PersonParams,
    behaviour: Behaviour | str = "normal",
    seed: int = 0,
    max_time_s: float = 60.0,
    *,
    route: NDArray[np.float64] | None = None,
    behaviours: Mapping[str, Behaviour] | None = None,
    leader_end: str = "A",
    mocap_noise: bool = True,
    rest_before_s: float = 0.0,
    rest_after_s: float = SETTLE_TIME,
) -> DyadResult:
    """Simulate one two-person carrying trial (see the module docstring).

    Args:
        workspace: the layout (walls, start, goal, reference path).
        object_preset: the carried object or a preset name.
        leader, follower: the two persons; their ``role`` is set to leader/follower here.
        behaviour: instruction (name or `Behaviour`), applied to both persons' intent parameters.
        seed: random seed; a seed reproduces the trial exactly.
        max_time_s: timeout (s of simulated time).
        route: ``(M, 2)`` intended route; default `intent_route(workspace, behaviour)`.
        behaviours: name table for `behaviour` (e.g. a cohort's), default the built-ins.
        leader_end: the end the leader holds, ``'A'`` (front, +x) or ``'B'``.
        mocap_noise: add motion-capture noise to ``pose7`` (``pose7_true`` is always clean).
        rest_before_s: recording time (s) before the persons' clock starts (they stand holding).
        rest_after_s: recording time (s) at rest after the goal is reached.
    """
    obj = _objects.object_preset(object_preset) if isinstance(object_preset, str) else object_preset
    b = behaviour if isinstance(behaviour, Behaviour) else behaviour_by_name(behaviour, behaviours)
    if leader_end not in ("A", "B"):
        raise ValueError(f"leader_end: must be 'A' or 'B', got {leader_end!r}")
    if not (math.isfinite(max_time_s) and max_time_s > 0):
        raise ValueError(f"max_time_s: must be a positive number of seconds, got {max_time_s!r}")
    for key, value in (("rest_before_s", rest_before_s), ("rest_after_s", rest_after_s)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{key}: must be a non-negative number of seconds, got {value!r}")
    if leader.person_id == follower.person_id:
        raise ValueError(
            f"leader and follower must be different persons, both are {leader.person_id!r}"
        )
    path = intent_route(workspace, b) if route is None else np.asarray(route, dtype=float)
    # independent streams: leader, follower, motion capture (one seed fixes all three)
    rng_leader, rng_follower, rng_mocap = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )

    dt_c = 1.0 / DEMONSTRATION_RATE_HZ
    pre_ticks = round(rest_before_s * DEMONSTRATION_RATE_HZ)
    n_ticks = pre_ticks + round(max_time_s * DEMONSTRATION_RATE_HZ)
    scene = Scene.from_spec(build_scene_spec(workspace, obj))
    if abs(scene.timestep * PHYSICS_STEPS_PER_CONTROL - dt_c) > 1e-12:
        raise RuntimeError("physics step and control period are inconsistent")
    half_chord = 0.5 * obj.grip_separation
    route_tab = Route(path, half_chord)
    follower_end = "B" if leader_end == "A" else "A"
    p_lead = apply_behaviour(leader.replace(role="leader"), b)
    p_follow = apply_behaviour(follower.replace(role="follower"), b)
    persons = [
        Person(p_lead, route_tab, obj, leader_end, dt_c, rng_leader, walls=workspace.walls),
        Person(p_follow, route_tab, obj, follower_end, dt_c, rng_follower, walls=workspace.walls),
    ]

    state = scene.object_state()
    for person in persons:
        person.reset(state)
    goal_x, goal_y = workspace.goal.x, workspace.goal.y
    m, d = scene.model, scene.data
    events: list[Event] = []
    qpos_rec: list[list[float]] = []
    wrench_rec: list[list[tuple[float, ...]]] = [[], []]
    intent_rec: list[list[tuple[float, float]]] = [[], []]
    nstep = PHYSICS_STEPS_PER_CONTROL
    moving = False
    in_contact = False
    goal_tick: int | None = None
    still_since = 0  # last tick the object moved faster than GOAL_SPEED
    settle_ticks = round(rest_after_s * DEMONSTRATION_RATE_HZ)
    t_person0 = pre_ticks * dt_c  # the persons' clock: negative while the recording's pre-roll runs
    for k in range(n_ticks + 1):
        t = k * dt_c
        state = scene.object_state()
        qpos_rec.append(scene.last_qpos)
        speed = math.hypot(state[12], state[13])
        if speed >= GOAL_SPEED:
            still_since = k
        if (
            not moving and speed > MOTION_SPEED and k >= pre_ticks
        ):  # sway while standing is no start
            moving = True
            events.append(Event(t, "motion_start"))
        if goal_tick is None:
            if (
                moving
                and speed < GOAL_SPEED
                and math.hypot(state[0] - goal_x, state[1] - goal_y) < GOAL_TOLERANCE
            ):
                goal_tick = k
                events.append(Event(t, "goal_reached"))
        elif k - max(goal_tick, still_since) >= settle_ticks:
            break  # at rest (slower than GOAL_SPEED) for rest_after_s since the goal
        if k == n_ticks:
            break
        wrenches = []
        levers = []
        for i, person in enumerate(persons):
            w = person.update(t - t_person0, state)
            wrenches.append(w)
            levers.append(person.lever)
            wrench_rec[i].append(w)
            intent_rec[i].append((person.s, person.v))
        scene.apply_wrenches(wrenches, levers)
        mujoco.mj_step(m, d, nstep=nstep)
        contact = scene.object_wall_contact()
        if contact and not in_contact:
            events.append(Event(t + dt_c, "collision", "object-wall"))
        in_contact = contact
    n = len(qpos_rec)
    for i in range(2):  # the last sample has no update after it: repeat the last wrench/intent
        wrench_rec[i].append(wrench_rec[i][-1] if wrench_rec[i] else persons[i].wrench)
        intent_rec[i].append(intent_rec[i][-1] if intent_rec[i] else (persons[i].s, persons[i].v))
    q = np.asarray(qpos_rec)
    pose_true = np.column_stack([q[:, :3], q[:, 4:7], q[:, 3:4]])
    pose_true[:, 3:] /= np.linalg.norm(pose_true[:, 3:], axis=1, keepdims=True)
    pose_true[:, 3:] = quat_make_continuous(pose_true[:, 3:])
    t_arr = np.arange(n, dtype=np.float64) * dt_c

    traces = []
    for i, person in enumerate(persons):
        body = _body_track(
            pose_true, obj.grip_offset(person.end), person.end, person.params.arm_reach
        )
        clearance = circle_wall_clearance(body[:, :2], workspace.walls, person.params.body_radius)
        for onset in _onsets(clearance < 0.0):
            events.append(
                Event(float(t_arr[onset]), "collision", f"person-wall ({person.params.person_id})")
            )
        traces.append(
            PersonTrace(
                person_id=person.params.person_id,
                role=person.params.role,
                end=person.end,
                body=body,
                wrench=np.asarray(wrench_rec[i][:n], dtype=float),
                s_intent=np.asarray([x[0] for x in intent_rec[i][:n]]),
                v_intent=np.asarray([x[1] for x in intent_rec[i][:n]]),
            )
        )
    if goal_tick is None:
        events.append(Event(float(t_arr[-1]), "timeout"))
    events.sort(key=lambda e: e.t)
    collided = any(e.kind == "collision" for e in events)
    outcome = "collision" if collided else ("goal" if goal_tick is not None else "timeout")
    pose_meas = add_mocap_noise(pose_true, rng_mocap) if mocap_noise else pose_true.copy()
    return DyadResult(
        t=t_arr,
        pose7=pose_meas,
        pose7_true=pose_true,
        leader=traces[0],
        follower=traces[1],
        events=events,
        outcome=outcome,
        route=path,
        layout=workspace.name,
        behaviour=b.name,
        object_name=obj.name,
        seed=int(seed),
        info={
            "route_length_m": route_tab.length,
            "physics_timestep_s": PHYSICS_TIMESTEP,
            "rest_before_s": pre_ticks * dt_c,
            "rest_after_s": settle_ticks * dt_c,
        },
    )


def _body_track(
    pose7: NDArray, offset: tuple[float, float, float], end: str, reach: float
) -> NDArray:
    """Body centre (x, y) and facing yaw (N, 3) of the carrier at `end`.

    Both carriers face the direction of travel (+x of the object): the body centre is the grip
    pushed outward along the object's x axis, by `reach` for the rear carrier (end B, grip in front
    of the body) and by ``FRONT_REACH_FRACTION * reach`` for the front carrier (end A, grip behind).
    """
    R = Rotation.from_quat(pose7[:, 3:]).as_matrix()
    sign = 1.0 if end == "A" else -1.0
    if end == "A":
        reach *= FRONT_REACH_FRACTION
    ox, oy, oz = offset
    xaxis = R[:, :2, 0]
    xaxis = xaxis / np.maximum(np.linalg.norm(xaxis, axis=1, keepdims=True), 1e-12)
    grip = pose7[:, :2] + R[:, :2, :] @ np.array([ox, oy, oz])
    body = grip + sign * reach * xaxis
    yaw = np.arctan2(xaxis[:, 1], xaxis[:, 0])
    return np.column_stack([body, yaw])


def _onsets(mask: NDArray[np.bool_]) -> list[int]:
    """Indices where `mask` becomes True."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    rising = np.flatnonzero(m[1:] & ~m[:-1]) + 1
    return ([0] if m[0] else []) + rising.tolist()
