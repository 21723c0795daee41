# The paper's robot: Neobotix MMO-700 (MPO-700 omnidirectional base + UR10e + Schmalz/OnRobot VG10
# suction cup), as its ROS 2 drivers offer it. Topics are ROS names (the bridge adds DDS's `rt/`).
# Schema and how to bring the drivers up: docs/robot_bridge.md.
name: mmo700_ur10e
description: >
  UR10e on ur_robot_driver (ros2_control, forward_velocity_controller active), MPO-700 base on
  neo_mpo_700-2 (cmd_vel in, odom out), the UR10e's built-in F/T sensor via
  force_torque_sensor_broadcaster, OptiTrack rigid bodies via a mocap bridge (e.g. mocap4r2).
domain_id: 0                # ROS_DOMAIN_ID of the robot's ROS 2 system
control_rate_hz: 500        # the UR10e's control rate; the loop's period is 2 ms
ft_zero_s: 0.5              # average the F/T reading this long at the start and subtract it (the paper zeroes it)

# The UR10e's joints as /joint_states names them, base to wrist 3 (PROACT's u[:6] order). The
# forward_velocity_controller must list its joints in this same order (ur_controllers.yaml does).
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]

frames:
  world: map                # the motion-capture frame (REP-105 map): mocap poses' header.frame_id
  odom: odom                # the base odometry's header.frame_id
  base: base_link           # ... and its child_frame_id (the twist is in this frame)
  ft_sensor: tool0          # the wrench's header.frame_id (the UR10e's sensor reports at the flange)
  ee_in_ft_sensor:          # PROACT's ee frame (the suction cup's face) in the F/T frame: VG10 offset
    xyz: [0.0, 0.0, 0.125]
    quat_xyzw: [0.0, 0.0, 0.0, 1.0]

topics:
  joint_states:     {name: /joint_states, rate_hz: 500, reliability: best_effort, depth: 1}
  odometry:         {name: /odom, rate_hz: 50, reliability: best_effort, depth: 1}
  wrench:           {name: /force_torque_sensor_broadcaster/wrench, rate_hz: 500, reliability: best_effort, depth: 1}
  mocap_object:     {name: /mocap/object/pose, rate_hz: 120, reliability: best_effort, depth: 1}
  mocap_robot_base: {name: /mocap/robot_base/pose, rate_hz: 120, reliability: best_effort, depth: 1}
  arm_command:      {name: /forward_velocity_controller/commands, reliability: reliable, depth: 1}
  base_command:     {name: /cmd_vel, reliability: reliable, depth: 1}

limits:
  joint_velocity_rad_s: [2.0944, 2.0944, 3.1416, 3.1416, 3.1416, 3.1416]   # UR10e (the URDF's)
  base_velocity: {vx_m_s: 0.8, vy_m_s: 0.8, wz_rad_s: 1.5}                  # the paper, §V
  max_age_s:                # watchdog: a stream older than this stops the robot (zero command)
    joint_states: 0.02      # 10 periods at 500 Hz
    odometry: 0.1           # 5 periods at 50 Hz
    wrench: 0.02
    mocap_object: 0.1       # 12 periods at 120 Hz (the controller ramps a stale prediction down after 0.15 s)
    mocap_robot_base: 0.1
  command_timeout_s: 0.1    # the drivers stop without a command for this long (the simulator does)
