# Human-dyad training layout: a 1.7 m corridor with a tight 90-degree turn (the object pivots).
name: train_tight_corner
description: >-
  Dyad training layout: 1.7 m wide corridors (east, then north) with a 90-degree left turn so
  tight that the team slows down and pivots the object around its centre (about 5.3 m).
clearance: 0.45
boundary:
  polygon: [[0.0, 0.0], [4.5, 0.0], [4.5, 5.5], [2.8, 5.5], [2.8, 1.7], [0.0, 1.7]]
start: {x: 1.6, y: 0.85, yaw_deg: 0.0}
goal: {x: 3.65, y: 3.9, yaw_deg: 90.0}
reference_path:
  # Corridor centre lines, the corner rounded with a 0.45 m arc.
  waypoints: [[1.6, 0.85], [3.65, 0.85], [3.65, 3.9]]
  corner_radius: 0.45
  spacing: 0.1
