# Human-dyad training layout: two staggered obstacles, a slalom (right then left around them).
name: train_slalom
description: >-
  Dyad training layout: 10 m x 5 m room with two staggered 0.6 m thick barriers, one from the
  south wall and one from the north wall, each leaving a 2.1 m passage; the route weaves over the
  first and under the second (about 8.1 m).
clearance: 0.45
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 10.0, ymax: 5.0}
obstacles:
  - rectangle: {xmin: 3.0, ymin: 0.0, xmax: 3.6, ymax: 2.9}
  - rectangle: {xmin: 6.4, ymin: 2.1, xmax: 7.0, ymax: 5.0}
start: {x: 1.6, y: 3.6, yaw_deg: 0.0}
goal: {x: 8.4, y: 1.4, yaw_deg: 0.0}
