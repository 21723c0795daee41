# Human-dyad training layout: a U-turn around the end of a partition.
name: train_uturn
description: >-
  Dyad training layout: 7.0 m x 4.6 m room with a 0.2 m partition from the west wall to x = 4.8 m;
  the route goes east in the 2.2 m south lane, turns 180 degrees around the partition's end and
  comes back west in the north lane, so start and goal face opposite ways (about 9.2 m).
clearance: 0.45
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 7.0, ymax: 4.6}
obstacles:
  - rectangle: {xmin: 0.0, ymin: 2.2, xmax: 4.8, ymax: 2.4}
start: {x: 1.6, y: 1.1, yaw_deg: 0.0}
goal: {x: 1.6, y: 3.5, yaw_deg: 180.0}
