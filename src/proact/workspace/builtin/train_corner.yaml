# Human-dyad training layout: an L-shaped room, one 90-degree left turn.
name: train_corner
description: >-
  Dyad training layout: L-shaped room (a 2.6 m wide corridor east, then a 2.6 m wide corridor
  north); the route turns left around the inner corner (about 6.4 m).
clearance: 0.45
boundary:
  polygon: [[0.0, 0.0], [7.0, 0.0], [7.0, 6.0], [4.4, 6.0], [4.4, 2.6], [0.0, 2.6]]
start: {x: 1.6, y: 1.3, yaw_deg: 0.0}
goal: {x: 5.7, y: 4.4, yaw_deg: 90.0}
