r"""Human-robot episodes: a simulated person and the simulated MMO-700 carry the object together.

`Episode` builds the MuJoCo world once (SIM-A's scene of the layout with the object,
`proact.sim.scene`, plus the robot, `proact.sim.robot_sim`), and each `Episode.reset` starts a
trial; `Episode.step` executes one 500 Hz velocity command and returns what the robot observes
(`proact.robot.interface.RobotObservation`) — the controller sees nothing else.

**One tick** (2 ms): the drives' reference advances with the command (lag, acceleration limits);
the person updates at the control rate (SIM-A's `proact.sim.person.Person`, the same agent as in
the dyads, here the **leader** who knows the route, holding its end of the object; the robot is its
partner) and its wrench is held over the tick; then two 1 ms physics steps, each
``mj_step1`` → servo targets and the suction-grasp wrench (`proact.sim.grasp`) → ``mj_step2``.
After the tick the F/T sensor reads the mean grasp wrench of the two steps, odometry integrates
the base velocity, motion capture samples at 120 Hz, events are checked and a log row is written.

**Initial placement.** The object at the workspace start (level, its long axis along the start
yaw, the direction of travel; end A at the front). ``"robot_ahead"``: the robot holds end A, the
person end B (walking behind); ``"robot_behind"``: the reverse. The robot's cup sits on the end
face (at the preset's grip height and lateral offset, z into the object, y up), the arm in the
nominal posture `RobotModel.q_arm_nominal`, and the base pose is solved from the nominal ee pose
in the base frame: :math:`T_{world,base} = T_{world,ee}\,T_{base,ee}^{-1}`, projected on the floor
plane. So the robot can hold it there, the object is carried at the robot's nominal ee height
(0.95 m; ``carry_height``) rather than the preset's 0.75 m: the person adapts to the robot. If the
robot's footprint or the person's body would then come closer than ``START_CLEARANCE`` (5 cm) to a
wall or stand outside the room, or the object touch a wall (the robot reaches 1.5 m behind its
cup), the placement moves forward along the route in 5 cm steps until all are clear
(`proact.sim.placement.start_placement`, the same search the layout checks use); the shift is
logged as ``start_shift_m``. The arm and the
object then settle for ``SETTLE_TIME_S`` with zero commands while the person stands, and the F/T
sensor is zeroed (the paper zeroes it before each trial); ``t = 0`` follows.

**Termination** (``info["termination"]``, first match in this order):

- ``grasp_loss``: the suction grasp let go (`proact.sim.grasp`);
- ``collision``: the object or a robot geom touches a wall (MuJoCo contacts), or the person's body
  circle reaches a wall (geometry, checked every ``PERSON_CHECK_EVERY`` ticks = 100 Hz); each
  onset is attributed (`proact.sim.collisions`): the body (base, arm, the object's robot or person
  end, the person), the wall segment's index and name, the time and the contact point;
- ``goal``: the object centre within ``GOAL_TOLERANCE`` (0.15 m) of the goal, its yaw within
  ``GOAL_YAW_TOLERANCE`` (20°) of the goal yaw, and slower than ``GOAL_SPEED`` (0.05 m/s) — the
  dyads' criterion plus the heading;
- ``timeout``: ``max_time_s`` reached.

Events (``t, kind, detail``; collisions also ``body, wall, wall_name, wall_segment, xy`` and, for
robot geoms, ``geom``) also record ``command_saturated`` onsets (a command beyond the speed limits,
clipped). A collision onset is one per (body, wall) pair that touches after at least 0.1 s
(``COLLISION_RELEASE_TICKS``) out of contact: a resting contact chatters in MuJoCo.

Deterministic: one `numpy.random.SeedSequence` from ``seed`` spawns independent streams for the
person, the F/T sensor, motion capture and odometry, so a seed reproduces an episode bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.errors import InputError
from proact.events import Event
from proact.geometry.lie import quat_xyzw_from_yaw, wrap_angle
from proact.rates import CONTROL_DT, CONTROL_RATE_HZ
from proact.robot.interface import RobotObservation
from proact.robot.model import RobotModel
from proact.robot.urdf import N_U
from proact.sim import objects as _objects
from proact.sim.collisions import BODIES, wall_names
from proact.sim.dyad import GOAL_SPEED, GOAL_TOLERANCE, intent_route
from proact.sim.ft_sensor import FTSensor, FTSensorParams
from proact.sim.grasp import GraspParams, SuctionGrasp
from proact.sim.mocap import Mocap, MocapParams, MocapSample
from proact.sim.objects import ObjectPreset
from proact.sim.odometry import Odometry, OdometryParams
from proact.sim.person import Person
from proact.sim.person_params import PersonParams, behaviour_by_name
from proact.sim.placement import (
    START_CLEARANCE,
    START_SHIFT_MAX,
    PlacementWalls,
    TeamGeometry,
    start_placement,
    stepped_body_centre,
)
from proact.sim.robot_sim import SimRobot
from proact.sim.robot_spec import DriveParams, add_robot
from proact.sim.route import Route
from proact.sim.scene import PHYSICS_TIMESTEP, Scene, build_walls_spec, free_floor
from proact.sim.trial_log import TrialLog, TrialLogRecorder, write_trial_log
from proact.sim.wall_proximity import WallProximity
from proact.workspace import Workspace

__all__ = [
    "CONFIGURATIONS",
    "GOAL_YAW_TOLERANCE",
    "Episode",
    "run_episode",
]

CONFIGURATIONS = ("robot_ahead", "robot_behind")
PHYSICS_STEPS_PER_TICK = 2
SETTLE_TIME_S = 0.3
GOAL_YAW_TOLERANCE = math.radians(20.0)
PERSON_CHECK_EVERY = 5  # ticks (100 Hz)
COLLISION_RELEASE_TICKS = (
    50  # a (body, wall) pair out of contact this long (0.1 s) touches anew: no onsets of chatter
)
PERSON_EVERY = (
    2  # ticks: the person updates at 250 Hz (the dyads: 200 Hz), its wrench held in between
)
GATE_EVERY = 20  # ticks between robot wall-contact gatings (`SimRobot.gate_wall_contacts`)
GATE_MARGIN = 0.3  # m: no robot geom moves this far in GATE_EVERY ticks (40 ms at < 7.5 m/s)
TRACKED_BODIES = ("object", "robot_base")


class Episode:
    """A human-robot carrying episode (see the module docstring).

    Args:
        workspace: the layout (walls, start, goal, reference path).
        person: the simulated person; its role is set to ``leader``.
        configuration: ``"robot_ahead"`` (the robot holds the front end) or ``"robot_behind"``.
        object_preset: the carried object or a preset name (default the container).
        seed: random seed (person noise, sensor noise, mocap noise, odometry errors).
        max_time_s: timeout (s).
        controller_name: recorded in the log's metadata.
        route: ``(M, 2)`` route the person intends; default the layout's reference path or the
            planner's (`proact.sim.dyad.intent_route`).
        carry_height: grip height of the carried object (m); default the robot's nominal ee height.
        terminate_on_collision: end the episode at the first collision (default), or only log it.
        log_every: log every n-th tick (default 5: 100 Hz; 1 = every tick, 500 Hz).
        drive, grasp, ft_sensor, mocap, odometry: component parameters (defaults documented in
            their modules).
        robot: the kinematic model (`RobotModel`), default the packaged one.
        trial_id: the log's trial id (default ``"<layout>_<configuration>_s<seed>"``).
    """

    def __init__(
        self,
        workspace: Workspace,
        person: PersonParams,
        configuration: str = "robot_ahead",
        object_preset: ObjectPreset | str = "container",
        seed: int = 0,
        max_time_s: float = 60.0,
        *,
        controller_name: str = "",
        route: ArrayLike | None = None,
        carry_height: float | None = None,
        terminate_on_collision: bool = True,
        log_every: int = 5,
        drive: DriveParams | None = None,
        grasp: GraspParams | None = None,
        ft_sensor: FTSensorParams | None = None,
        mocap: MocapParams | None = None,
        odometry: OdometryParams | None = None,
        robot: RobotModel | None = None,
        trial_id: str | None = None,
    ) -> None:
        if configuration not in CONFIGURATIONS:
            raise InputError(
                f"configuration: must be one of {CONFIGURATIONS}, got {configuration!r}"
            )
        if not isinstance(person, PersonParams):
            raise ValueError(f"person: expected PersonParams, got {type(person).__name__}")
        if not (
            isinstance(max_time_s, (int, float)) and math.isfinite(max_time_s) and max_time_s > 0
        ):
            raise InputError(
                f"max_time_s: must be a positive number of seconds, got {max_time_s!r}"
            )
        if isinstance(log_every, bool) or not isinstance(log_every, int) or log_every < 1:
            raise InputError(f"log_every: must be an integer >= 1, got {log_every!r}")
        self.workspace = workspace
        self.configuration = configuration
        self.seed = int(seed)
        self.max_time_s = float(max_time_s)
        self.controller_name = str(controller_name)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.log_every = log_every
        self.drive = drive or DriveParams()
        self.grasp_params = grasp or GraspParams()
        self.ft_params = ft_sensor or FTSensorParams()
        self.mocap_params = mocap or MocapParams()
        self.odometry_params = odometry or OdometryParams()
        self.robot_model = robot or RobotModel()
        self.robot_end = "A" if configuration == "robot_ahead" else "B"
        self.person_end = "B" if self.robot_end == "A" else "A"
        self.person_params = person.replace(role="leader")
        self._trial_id = trial_id

        rm = self.robot_model
        self._T_base_ee = rm.ee_pose(rm.q_arm_nominal, np.zeros(3))
        base_obj = (
            _objects.object_preset(object_preset)
            if isinstance(object_preset, str)
            else object_preset
        )
        height = float(self._T_base_ee[2, 3]) if carry_height is None else float(carry_height)
        if not (math.isfinite(height) and height > 0):
            raise InputError(f"carry_height: must be a positive height in m, got {carry_height!r}")
        self.obj = dataclasses.replace(base_obj, grip_height=height)
        self.route_xy = (
            np.asarray(intent_route(workspace, behaviour_by_name("normal")), dtype=float)
            if route is None
            else np.asarray(route, dtype=float)
        )
        self.route = Route(self.route_xy, 0.5 * self.obj.grip_separation)
        self.walls = np.asarray(workspace.walls, dtype=float).reshape(-1, 2, 2)
        self._wall_proximity = WallProximity(self.walls)
        self.wall_names = wall_names(
            workspace
        )  # per segment of self.walls, for the collision events
        self.team = TeamGeometry(
            configuration,
            self.obj,
            self._T_base_ee,
            np.asarray(rm.footprint_base, dtype=float),
            self.person_params.arm_reach,
            self.person_params.body_radius,
        )
        self._placement_walls = PlacementWalls(self.walls, free_floor(workspace))
        self.start_shift_m, self._start_pose, self._start_base = self._initial_placement()

        x0, y0, yaw0 = self._start_pose
        spec = build_walls_spec(
            self.walls,
            self.obj,
            start_xy_yaw=(x0, y0, yaw0),
            markers=(
                ("start_marker", workspace.start.x, workspace.start.y),
                ("goal_marker", workspace.goal.x, workspace.goal.y),
            ),
            free_region=free_floor(workspace),
        )
        add_robot(spec, self.drive, str(rm.urdf_path))
        self.scene = Scene.from_spec(spec)
        self.model, self.data = self.scene.model, self.scene.data
        if abs(self.scene.timestep * PHYSICS_STEPS_PER_TICK - CONTROL_DT) > 1e-12:
            raise RuntimeError("physics step and control period are inconsistent")
        self.sim_robot = SimRobot(
            self.model, self.data, rm.qdot_arm_max, self.drive, CONTROL_DT, str(rm.urdf_path)
        )
        self.grasp = SuctionGrasp(
            self.model, self.data, self.sim_robot.ee_body, self.scene.body_id, self.grasp_params
        )
        self.n_ticks = round(self.max_time_s * CONTROL_RATE_HZ)
        self._settle_ticks = round(SETTLE_TIME_S * CONTROL_RATE_HZ)
        self._done = True
        self._t = 0.0
        self._vel_buf = np.zeros(6)
        self._obs: RobotObservation | None = None
        self.events: list[Event] = []
        self.termination: str | None = None
        self._body_turn = 0.0

    # ----------------------------------------------------------------------------- placement

    def _person_xy(
        self,
        px: float,
        py: float,
        r00: float,
        r01: float,
        r02: float,
        r10: float,
        r11: float,
        r12: float,
    ) -> tuple[float, float]:
        """The person's body centre from the object pose (position, first two rows of R): behind
        (or, in front, ahead of) its grip on the object's axis, turned about the grip where that
        keeps it off a wall (`proact.sim.placement.stepped_body_centre`)."""
        ox, oy, oz = self.obj.grip_offset(self.person_end)
        n = math.hypot(r00, r10) or 1.0
        params = self.person_params
        x, y, self._body_turn = stepped_body_centre(
            px + r00 * ox + r01 * oy + r02 * oz,
            py + r10 * ox + r11 * oy + r12 * oz,
            r00 / n,
            r10 / n,
            self.person_end,
            params.arm_reach,
            params.body_radius,
            params.wall_clearance,
            self._wall_proximity,
            self._body_turn,
        )
        return x, y

    def _initial_placement(self) -> tuple[float, tuple[float, float, float], NDArray[np.float64]]:
        found = start_placement(
            self.team, self._placement_walls, self.workspace.start, self.route, START_CLEARANCE
        )
        if found is None:
            where = self.workspace.source or f"workspace {self.workspace.name!r}"
            start = self.workspace.start
            raise InputError(
                f"{where}: start (x {start.x:.2f}, y {start.y:.2f}): no start for configuration "
                f"{self.configuration!r} within {START_SHIFT_MAX} m along the route where the "
                f"robot footprint and the person's body keep {START_CLEARANCE} m from every wall "
                "inside the room and the object touches none (see `proact workspace check`)"
            )
        return found

    # ----------------------------------------------------------------------------- episode

    @property
    def trial_id(self) -> str:
        """The log's trial id: as given, else ``"<layout>_<configuration>_s<seed>"``."""
        return self._trial_id or f"{self.workspace.name}_{self.configuration}_s{self.seed}"

    @property
    def t(self) -> float:
        """Time since the trial start (s)."""
        return self._t

    @property
    def done(self) -> bool:
        return self._done

    def observation(self) -> RobotObservation:
        """The latest observation (after `reset` or the last `step`)."""
        if self._obs is None:
            raise RuntimeError("Episode.observation: call reset() first")
        return self._obs

    def set_person_agent(self, agent: Any) -> None:
        """Replace the person for the rest of this trial by `agent` (anything with the person's
        ``update(t, object_state) -> wrench``, ``wrench`` and ``lever``, e.g. `FixedGripWrench`);
        the next `reset` restores the simulated person."""
        if not all(hasattr(agent, a) for a in ("update", "wrench", "lever")):
            raise ValueError(f"person agent {agent!r}: needs update(t, state), wrench and lever")
        self.person = agent

    def reset(self, seed: int | None = None) -> RobotObservation:
        """Start a trial (optionally with a new `seed`); returns the observation at ``t = 0``."""
        if seed is not None:
            self.seed = int(seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        x0, y0, yaw0 = self._start_pose
        self.scene.set_object_pose([x0, y0, self.obj.com_height, *quat_xyzw_from_yaw(yaw0)])
        self.sim_robot.place(self.robot_model.q_arm_nominal, self._start_base)
        mujoco.mj_forward(m, d)
        self.grasp.attach()
        self._st = self.scene.object_state()
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(4)]
        rng_person, rng_ft, rng_mocap, rng_odom = streams
        self.person = Person(
            self.person_params,
            self.route,
            self.obj,
            self.person_end,
            PERSON_EVERY * CONTROL_DT,
            rng_person,
            steers_partner=self.person_end == "B",  # robot ahead: the person steers it from behind
            walls=self.walls,
        )
        self.person.reset(self.scene.object_state())
        self.ft = FTSensor(self.ft_params, rng_ft, CONTROL_DT)
        self.odometry = Odometry(self.odometry_params, rng_odom)
        self.events = []
        self.termination = None
        self._done = False
        self._saturated = False
        self._in_contact: dict[tuple[str, int], int] = {}
        self._u = [0.0] * N_U
        self._phys_ticks = 0
        # settle: robot commanded zero, person standing (t < 0 < start_delay), then zero the F/T
        for k in range(self._settle_ticks):
            if self._physics_tick(-SETTLE_TIME_S + k * CONTROL_DT):
                raise InputError(
                    f"episode {self.trial_id!r}: the suction grasp cannot hold object "
                    f"{self.obj.name!r} ({self.obj.mass:g} kg) at rest: {self.grasp.break_mode}"
                )
            self._wrench_meas = self.ft.read(self._wrench_true)
        self.ft.zero()
        self._wrench_meas = self.ft.read(self._wrench_true)
        self._t = 0.0
        self._tick = 0
        q = self.sim_robot.joint_positions()
        self.odometry.start(float(q[6]), float(q[7]), float(q[8]))
        self.mocap = Mocap(self.mocap_params, rng_mocap, TRACKED_BODIES)
        self._mocap_sample: MocapSample | None = None
        self.mocap.reset(0.0, self._true_poses)
        self._recorder = TrialLogRecorder(self.n_ticks // self.log_every + 2)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        st = self._st
        self._body_turn = 0.0  # rad: the person's body turned about its grip (stepping aside)
        self._person_pos = self._person_xy(st[0], st[1], st[3], st[4], st[5], st[6], st[7], st[8])
        self._record(st)
        self._obs = self._observe()
        return self._obs

    def _physics_tick(self, t: float) -> bool:
        """One control period of physics from time `t`; returns True if the grasp broke."""
        m, d = self.model, self.data
        robot = self.sim_robot
        if self._phys_ticks % GATE_EVERY == 0:
            robot.gate_wall_contacts(self._wall_proximity, GATE_MARGIN)
        robot.advance_reference()
        if self._phys_ticks % PERSON_EVERY == 0:
            w = self.person.update(t, self._st)
            self.grasp.base_xfrc_obj = self.scene.apply_wrenches((w,), (self.person.lever,))
        self._phys_ticks += 1
        broke = False
        grasp = self.grasp
        wrenches = []
        for j in range(PHYSICS_STEPS_PER_TICK):
            mujoco.mj_step1(m, d)
            robot.write_servo(j * PHYSICS_TIMESTEP)
            broke |= grasp.apply(t + j * PHYSICS_TIMESTEP)
            wrenches.append(grasp.wrench_ee)
            mujoco.mj_step2(m, d)
        self._wrench_true = [sum(c) / PHYSICS_STEPS_PER_TICK for c in zip(*wrenches, strict=True)]
        self._st = self.scene.object_state()
        return broke

    def step(self, u: ArrayLike) -> tuple[RobotObservation, bool, dict[str, Any]]:
        """Execute the velocity command ``u`` (9,) for one control period (2 ms).

        Returns ``(observation, done, info)``; ``info`` has ``t``, ``termination`` (None while
        running), ``events`` (new this tick, as dicts), ``grasp_load`` and ``saturated``.
        """
        if self._done:
            raise RuntimeError("Episode.step: the episode is over (or not started): call reset()")
        saturated = self.sim_robot.set_command(u)
        self._u = self.sim_robot.received
        t0 = self._t
        broke = self._physics_tick(t0)
        self._tick += 1
        t = self._tick * CONTROL_DT
        self._t = t
        self._wrench_meas = self.ft.read(self._wrench_true)
        self._update_odometry()
        self.mocap.update(t, self._true_poses)
        n_events = len(self.events)
        if saturated and not self._saturated:
            self.events.append(
                Event(t, "command_saturated", "command beyond the speed limits, clipped")
            )
        self._saturated = saturated
        ends: list[str] = []
        if broke:
            self.events.append(Event(t, "grasp_loss", self.grasp.break_mode))
            ends.append("grasp_loss")
        st = self._st
        # the person's body centre: needed by its wall check and by a log row only
        person_due = self._tick % PERSON_CHECK_EVERY == 0
        log_due = self._tick % self.log_every == 0
        if person_due or log_due:
            self._person_pos = self._person_xy(
                st[0], st[1], st[3], st[4], st[5], st[6], st[7], st[8]
            )
        if self._check_collisions(t):
            ends.append("collision")
        if self._goal_reached(st):
            self.events.append(Event(t, "goal", "object at the goal pose"))
            ends.append("goal")
        if not self.terminate_on_collision and "collision" in ends:
            ends.remove("collision")
        if not ends and self._tick >= self.n_ticks:
            self.events.append(Event(t, "timeout", f"{self.max_time_s:g} s"))
            ends.append("timeout")
        if ends:
            self.termination = ends[0]
            self._done = True
        if self._done or log_due:
            if not (person_due or log_due):  # the last row of a trial ended between log rows
                self._person_pos = self._person_xy(
                    st[0], st[1], st[3], st[4], st[5], st[6], st[7], st[8]
                )
            # mj_step2 leaves poses and velocities of the step's start in xpos/cvel: refresh them
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_comVel(self.model, self.data)
            self._record(st)
        self._obs = self._observe()
        info = {
            "t": t,
            "termination": self.termination,
            "events": [e.to_dict() for e in self.events[n_events:]]
            if len(self.events) > n_events
            else [],
            "grasp_load": self.grasp.utilisation,
            "saturated": saturated,
        }
        return self._obs, self._done, info

    # ----------------------------------------------------------------------------- checks

    def _object_end(self, x: float, y: float, z: float) -> str:
        """``object_robot_end`` if the world point lies on the robot's side of the object's centre
        (object frame x > 0 for end A), else ``object_person_end``."""
        st = self._st
        x_obj = st[3] * (x - st[0]) + st[6] * (y - st[1]) + st[9] * (z - st[2])  # (R^T (p - c))_x
        return (
            "object_robot_end" if (x_obj >= 0.0) == (self.robot_end == "A") else "object_person_end"
        )

    def _check_collisions(self, t: float) -> bool:
        """Log attributed collision onsets (robot parts, object ends, person with walls,
        `proact.sim.collisions`): one per (body, wall) pair that touches after more than
        ``COLLISION_RELEASE_TICKS`` out of contact, so a resting contact that MuJoCo makes and
        breaks from step to step is one onset; True if any is in contact now."""
        if not self.data.ncon and not self._in_contact and self._tick % PERSON_CHECK_EVERY:
            return False  # nothing touches and the person is not due for a check
        # (body, wall index) -> (contact point xy, robot geom name or "")
        now: dict[tuple[str, int], tuple[tuple[float, float], str]] = {}
        if self.data.ncon:
            for wall, (x, y, z) in self.scene.object_wall_contacts():
                now.setdefault((self._object_end(x, y, z), wall), ((x, y), ""))
            robot = self.sim_robot
            segment = self.scene.wall_segment
            for g, w, (x, y, _) in robot.wall_contact_points(segment):
                name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or str(g)
                now.setdefault((robot.geom_part[g], segment[w]), ((x, y), name))
        tick = self._tick
        held = self._in_contact  # (body, wall) -> last tick in contact
        person_due = tick % PERSON_CHECK_EVERY == 0
        if person_due:
            x, y = self._person_pos
            for wall, _, xy in self._wall_proximity.touching(x, y, self.person_params.body_radius):
                now.setdefault(("person", wall), (xy, ""))
        onsets = sorted((k for k in now if k not in held), key=lambda k: (BODIES.index(k[0]), k[1]))
        for body, wall in onsets:
            xy, geom = now[(body, wall)]
            self.events.append(self._collision_event(t, body, wall, xy, geom))
        for key in now:
            held[key] = tick
        last_check = tick - tick % PERSON_CHECK_EVERY
        touching = bool(now) or (
            not person_due
            and any(k[0] == "person" and last == last_check for k, last in held.items())
        )
        for key in [k for k, last in held.items() if tick - last > COLLISION_RELEASE_TICKS]:
            del held[key]  # out of contact long enough: a new touch is a new onset
        return touching  # between person checks the last finding holds

    def _collision_event(
        self, t: float, body: str, wall: int, xy: tuple[float, float], geom: str
    ) -> Event:
        """The ``collision`` event of `body` touching segment `wall` at `xy`; its detail keeps the
        old prefixes (``object-wall``, ``robot-wall``, ``person-wall``) for readers of the text."""
        name = self.wall_names[wall]
        (x0, y0), (x1, y1) = self.walls[wall].tolist()
        prefix = (
            "robot"
            if body in ("base", "arm")
            else "object"
            if body.startswith("object")
            else "person"
        )
        who = f"{body} ({geom})" if geom else body
        detail = f"{prefix}-wall: {who} with wall {wall} ({name}) at ({xy[0]:.2f}, {xy[1]:.2f}) m"
        return Event(
            t,
            "collision",
            detail,
            body=body,
            wall=wall,
            wall_name=name,
            wall_segment=((x0, y0), (x1, y1)),
            xy=(float(xy[0]), float(xy[1])),
            geom=geom or None,
        )

    def _goal_reached(self, st: tuple[float, ...]) -> bool:
        goal = self.workspace.goal
        if math.hypot(st[0] - goal.x, st[1] - goal.y) >= GOAL_TOLERANCE:
            return False
        if math.hypot(st[12], st[13]) >= GOAL_SPEED:
            return False
        yaw = math.atan2(st[6], st[3])
        return abs(wrap_angle(yaw - goal.yaw)) < GOAL_YAW_TOLERANCE

    # ----------------------------------------------------------------------------- sensors

    def _update_odometry(self) -> None:
        """Integrate the base's body velocity into the odometry (`proact.sim.odometry`)."""
        vx, vy, wz = self.sim_robot.base_twist_body()
        self.odometry.update(vx, vy, wz, CONTROL_DT)

    def _true_poses(self) -> dict[str, list[float]]:
        a = self.scene.qpos_adr
        x, y, z, qw, qx, qy, qz = self.data.qpos[a : a + 7].tolist()
        bx, by, yaw = self.sim_robot._qpos_block[:3].tolist()
        return {
            "object": [x, y, z, qx, qy, qz, qw],
            "robot_base": [bx, by, 0.0, *quat_xyzw_from_yaw(yaw)],
        }

    def _observe(self) -> RobotObservation:
        robot = self.sim_robot
        sample = self.mocap.latest()
        if (
            sample is not self._mocap_sample
        ):  # one dict per capture, shared by the observations until the next
            self._mocap_sample = sample
            self._mocap_obs: dict[str, NDArray[np.float64] | float] = {
                "object": sample.poses["object"],
                "robot_base": sample.poses["robot_base"],
                "t_mocap": sample.t,
            }
        return RobotObservation(
            t=self._t,
            q_arm=robot._qpos_block[3:].copy(),
            qdot_arm=robot._qvel_block[3:].copy(),
            base_pose_odom=np.array(self.odometry.pose),
            base_twist=np.array(self.odometry.twist),
            wrench_ee=self._wrench_meas,
            mocap=self._mocap_obs,
        )

    def _record(self, st: tuple[float, ...]) -> None:
        d = self.data
        a, b = self.scene.qpos_adr, self.scene.dof_adr
        x, y, z, qw, qx, qy, qz = d.qpos[a : a + 7].tolist()
        vx, vy, vz, wx, wy, wz = d.qvel[b : b + 6].tolist()
        R = d.xmat[self.scene.body_id].tolist()
        # body twist: COM velocity into obj coordinates (R^T v); the free joint's angular part is
        # body-frame
        obj_twist = [
            R[0] * vx + R[3] * vy + R[6] * vz,
            R[1] * vx + R[4] * vy + R[7] * vz,
            R[2] * vx + R[5] * vy + R[8] * vz,
            wx,
            wy,
            wz,
        ]
        eb = self.sim_robot.ee_body
        ee_p = d.xpos[eb].tolist()
        ew, ex, ey, ez = d.xquat[eb].tolist()
        vel = self._vel_buf
        mujoco.mj_objectVelocity(
            self.model, d, mujoco.mjtObj.mjOBJ_XBODY, eb, vel, 1
        )  # local: (ω, v) in ee
        q = self.sim_robot.joint_positions().tolist()
        row = [
            self._t,
            x,
            y,
            z,
            qx,
            qy,
            qz,
            qw,
            *obj_twist,
            *ee_p,
            ex,
            ey,
            ez,
            ew,
            float(vel[3]),
            float(vel[4]),
            float(vel[5]),
            float(vel[0]),
            float(vel[1]),
            float(vel[2]),
            *self._wrench_meas.tolist(),
            *list(self._wrench_true),
            *self._u,
            *q[:6],
            *q[6:],
            *list(self.odometry.pose),
            *list(self._person_pos),
            *list(self.person.wrench),
            self.grasp.utilisation,
            1.0 if self.grasp.attached else 0.0,
        ]
        self._recorder.append(row)

    # ----------------------------------------------------------------------------- log

    def metadata(self) -> dict[str, Any]:
        """The episode's settings and (so far) outcome, as stored in the log."""
        events = [e.to_dict() for e in self.events]
        goal_t = next((e.t for e in self.events if e.kind == "goal"), None)
        return {
            "trial_id": self.trial_id,
            "layout": self.workspace.name,
            "workspace": self.workspace.to_dict(),
            "reference_route": self.route_xy.tolist(),
            "person": self.person_params.to_dict(),
            "person_end": self.person_end,
            "configuration": self.configuration,
            "seed": self.seed,
            "controller": self.controller_name,
            "object": self.obj.to_dict(),
            "max_time_s": self.max_time_s,
            "control_rate_hz": CONTROL_RATE_HZ,
            "log_rate_hz": CONTROL_RATE_HZ / self.log_every,
            "physics_timestep_s": PHYSICS_TIMESTEP,
            "start_shift_m": self.start_shift_m,
            "robot_footprint_base": self.robot_model.footprint_base.tolist(),
            "params": {
                "drive": self.drive.to_dict(),
                "grasp": self.grasp_params.to_dict(),
                "ft_sensor": self.ft_params.to_dict(),
                "mocap": self.mocap_params.to_dict(),
                "odometry": self.odometry_params.to_dict(),
            },
            "events": events,
            "termination": self.termination,
            "outcome": self.termination or "running",
            "duration_s": self._t,
            "completion_time_s": goal_t,
        }

    def log(self) -> TrialLog:
        """The per-trial log so far (all rows since `reset`)."""
        if self._obs is None:
            raise RuntimeError("Episode.log: call reset() first")
        return self._recorder.finish(self.metadata())

    def save_log(self, path: str | Path) -> TrialLog:
        """Write the log to `path` (Parquet, atomically) and return it."""
        log = self.log()
        write_trial_log(path, log)
        return log


def run_episode(
    episode: Episode,
    controller_step: Callable[[RobotObservation], ArrayLike],
    *,
    on_step: Callable[[RobotObservation, dict[str, Any]], None] | None = None,
) -> TrialLog:
    """Reset `episode` and run it to termination with ``u = controller_step(observation)`` each
    tick; `on_step(observation, info)` is called after every step. Returns the log."""
    obs = episode.reset()
    done = False
    while not done:
        obs, done, info = episode.step(controller_step(obs))
        if on_step is not None:
            on_step(obs, info)
    return episode.log()
