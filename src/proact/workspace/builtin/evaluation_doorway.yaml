# A second evaluation workspace for the generalization run of the pilot study (docs/study.md):
# never used in calibration or training. 5.4 m x 4.5 m, one partition across the room with a
# 1.4 m doorway; the route turns right, passes the doorway, and turns right again (the evaluation
# layout turns left, left, right, right through open lanes, with no doorway).
name: evaluation_doorway
description: >-
  Generalization workspace (PROACT's design): 5.4 m x 4.5 m room split by a 0.2 m partition at
  y = 2.25-2.45 m with a 1.4 m doorway (x = 3.6-5.0 m); start heading east in the north half,
  right turn, south through the doorway, right turn, goal heading west in the south half.
clearance: 0.5
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 5.4, ymax: 4.5}
obstacles:
  # The partition west of the doorway and the short piece east of it.
  - rectangle: {xmin: 0.0, ymin: 2.25, xmax: 3.6, ymax: 2.45}
  - rectangle: {xmin: 5.0, ymin: 2.25, xmax: 5.4, ymax: 2.45}
start: {x: 2.0, y: 3.5, yaw_deg: 0.0}
goal: {x: 2.0, y: 1.1, yaw_deg: 180.0}
reference_path:
  # East in the north half, south through the doorway's centre line, west in the south half.
  waypoints: [[2.0, 3.5], [4.3, 3.5], [4.3, 1.1], [2.0, 1.1]]
  corner_radius: 0.7
  spacing: 0.1
