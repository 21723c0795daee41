# Human-dyad training layout: a 2.0 m wide L-shaped corridor, one 90-degree right turn.
name: train_corner_right
description: >-
  Dyad training layout: 2.0 m wide corridors (east, then south) meeting at a 90-degree right
  turn around the inner corner; tighter than train_corner, so the team turns at an evaluation-like
  yaw rate (about 5.6 m).
clearance: 0.45
boundary:
  polygon: [[0.0, 3.0], [3.6, 3.0], [3.6, 0.0], [5.6, 0.0], [5.6, 5.0], [0.0, 5.0]]
start: {x: 1.6, y: 4.0, yaw_deg: 0.0}
goal: {x: 4.6, y: 1.6, yaw_deg: -90.0}
reference_path:
  # Corridor centre lines, the corner rounded with a 0.5 m arc (the evaluation layout's are 0.6 m).
  waypoints: [[1.6, 4.0], [4.6, 4.0], [4.6, 1.6]]
  corner_radius: 0.5
  spacing: 0.1
