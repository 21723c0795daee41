# Human-dyad training layout: a staircase corridor, three successive 90-degree turns.
name: train_zigzag
description: >-
  Dyad training layout: a 2.0 m wide staircase corridor (east, north, east, north): three
  successive 90-degree turns, left, right, left, with 2-3 m between them (about 8.1 m).
clearance: 0.45
boundary:
  polygon: [[0.0, 0.0], [3.5, 0.0], [3.5, 2.5], [6.5, 2.5], [6.5, 7.0], [4.5, 7.0], [4.5, 4.5], [1.5, 4.5], [1.5, 2.0], [0.0, 2.0]]
start: {x: 1.6, y: 1.0, yaw_deg: 0.0}
goal: {x: 5.5, y: 5.4, yaw_deg: 90.0}
reference_path:
  # Corridor centre lines, corners rounded with 0.5 m arcs.
  waypoints: [[1.6, 1.0], [2.5, 1.0], [2.5, 3.5], [5.5, 3.5], [5.5, 5.4]]
  corner_radius: 0.5
  spacing: 0.1
