# PROACT pilot-study cohort: the simulated users of `proact study` (paper §V-B).
# The default cohort's published and free ranges (docs/person_model.md) with sub-ranges chosen by
# the calibration of docs/study.md ("Calibration"): Compliance-only and MPC trials of calibration
# users (study seed 1000), compared with the paper's two baseline rows; PROACT was never run while
# calibrating. Frozen with its record beside it (study.calibration.json: this file's SHA-256, the
# code version, the check); a test holds this file to that record.
# Sub-ranges (default range -> study sub-range), first calibration (Compliance-only row):
# preferred_speed 0.6-1.0 -> 0.6-0.65, max_accel 0.3-0.8 -> 0.3-0.5, max_decel 0.4-1.0 -> 0.4-0.6,
# lateral_accel 0.3-0.8 -> 0.3-0.4, lookahead 1.5-3.5 -> 2.5-3.5, sway_amplitude 0.005-0.015 ->
# 0.010-0.015, bob_amplitude 0.004-0.012 -> 0.008-0.012; second calibration (both rows):
# adapt_gain 0.5-5 -> 3-5 (MPC rows), steer_lead 0.3-1.0 -> 0.45-0.55 (Compliance-only robot_ahead);
# third (both rows, 12-18): arm_stiffness 200-800 -> 200-400 (steady carrying, no co-contraction);
# fourth (both rows, 12-18): rot_stiffness 10-40 -> 20-40 (the users who wedged the robot ahead of
# them had the lowest; more than the arms alone give at the container's 0.39 m end: wrists stiffened
# while turning a partner from behind).
# Units: SI (m, s, N, kg, rad).
name: study
description: >-
  Pilot-study users (paper §V-B): the default cohort's ranges with the sub-ranges calibrated on
  Compliance-only and MPC against the paper's two baseline rows, PROACT held out (docs/study.md).

population:
  # Intent (doc 3.1): straight-path carrying speed below the comfortable unloaded 1.2-1.4 m/s
  preferred_speed: {dist: uniform, min: 0.6, max: 0.65}
  max_speed: {dist: uniform, min: 1.2, max: 1.6}
  max_accel: {dist: uniform, min: 0.3, max: 0.5}
  max_decel: {dist: uniform, min: 0.4, max: 0.6}
  max_jerk: {dist: uniform, min: 1.0, max: 3.0}
  # Turns (doc 3.2): lateral-acceleration limit and preview distance
  lateral_accel: {dist: uniform, min: 0.3, max: 0.4}
  lookahead: {dist: uniform, min: 2.5, max: 3.5}
  # Arm impedance (doc 3.3)
  arm_stiffness: {dist: uniform, min: 200.0, max: 400.0}
  arm_damping: {dist: uniform, min: 20.0, max: 60.0}
  rot_stiffness: {dist: uniform, min: 20.0, max: 40.0}
  rot_damping: {dist: uniform, min: 1.0, max: 4.0}
  # Force levels (doc 3.4)
  max_force: {dist: uniform, min: 60.0, max: 120.0}
  max_torque: {dist: uniform, min: 5.0, max: 12.0}
  # Timing (doc 3.5)
  reaction_delay: {dist: uniform, min: 0.10, max: 0.20}
  start_delay: {dist: uniform, min: 0.3, max: 0.8}
  # Gait (doc 3.6)
  sway_amplitude: {dist: uniform, min: 0.010, max: 0.015}
  bob_amplitude: {dist: uniform, min: 0.008, max: 0.012}
  stride_frequency: {dist: uniform, min: 0.8, max: 1.0}
  noise_std: {dist: uniform, min: 0.001, max: 0.005}
  speed_noise: {dist: uniform, min: 0.01, max: 0.05}
  # Following (doc 3.7)
  route_knowledge: {dist: uniform, min: 0.4, max: 0.9}
  follower_mass: {dist: uniform, min: 1.0, max: 5.0}
  follower_yield_time: {dist: uniform, min: 0.3, max: 0.8}
  route_gain: {dist: uniform, min: 0.5, max: 2.0}
  # Body (doc 3.8)
  arm_reach: {dist: uniform, min: 0.30, max: 0.40}
  body_radius: {dist: uniform, min: 0.20, max: 0.24}
  # Walls and partner adaptation (doc 3.9-3.10; free ranges)
  wall_clearance: {dist: uniform, min: 0.05, max: 0.15}
  adapt_gain: {dist: uniform, min: 3.0, max: 5.0}
  agree_tolerance: {dist: uniform, min: 0.1, max: 0.3}
  steer_lead: {dist: uniform, min: 0.45, max: 0.55}

# Trial-to-trial variation of one person (doc 4): coefficient of variation per parameter.
trial_variation:
  default: 0.03
  preferred_speed: 0.04
  reaction_delay: 0.10
  start_delay: 0.20
  arm_stiffness: 0.10
  arm_damping: 0.10
  noise_std: 0.15
  sway_amplitude: 0.15
  bob_amplitude: 0.15
  body_radius: 0.0
  arm_reach: 0.0

# Instructed behaviours (doc 5); these repeat the built-in values so users can see and edit them.
behaviours:
  normal: {}
  quickly: {speed_factor: 1.25, accel_factor: 1.3, jerk_factor: 1.3, lateral_accel_factor: 1.3}
  smoothly: {speed_factor: 0.9, accel_factor: 0.6, jerk_factor: 0.5, lateral_accel_factor: 0.8, noise_factor: 0.7}
  avoiding_obstacles: {speed_factor: 0.9, lateral_accel_factor: 0.8, lookahead_factor: 1.5, clearance_margin: 0.15}
