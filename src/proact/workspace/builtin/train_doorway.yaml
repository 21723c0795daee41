# Human-dyad training layout: two rooms joined by a 1.5 m doorway off the straight line.
name: train_doorway
description: >-
  Dyad training layout: 8.0 m x 5.0 m, split by a 0.2 m wall at x = 3.9-4.1 m with a 1.5 m
  doorway (y = 1.15-2.65 m) south of the line from start to goal, so the team turns towards the
  door, passes the narrow opening and turns back (about 6.6 m).
clearance: 0.45
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 8.0, ymax: 5.0}
obstacles:
  - rectangle: {xmin: 3.9, ymin: 0.0, xmax: 4.1, ymax: 1.15}
  - rectangle: {xmin: 3.9, ymin: 2.65, xmax: 4.1, ymax: 5.0}
start: {x: 1.6, y: 3.7, yaw_deg: 0.0}
goal: {x: 6.4, y: 3.7, yaw_deg: 0.0}
