# Human-dyad training layout: one central obstacle between start and goal.
name: train_obstacle
description: >-
  Dyad training layout: 9 m x 5 m room with a 1.2 m x 1.2 m obstacle slightly below the line
  from start to goal, so the team passes it on the north side (about 6.8 m).
clearance: 0.45
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 9.0, ymax: 5.0}
obstacles:
  - rectangle: {xmin: 3.9, ymin: 1.7, xmax: 5.1, ymax: 2.9}
start: {x: 1.6, y: 2.5, yaw_deg: 0.0}
goal: {x: 7.4, y: 2.5, yaw_deg: 0.0}
