name: dup
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 4.0, ymax: 4.0}
start: {x: 1.0, y: 1.0, yaw_deg: 0.0}
goal: {x: 3.0, y: 3.0, yaw_deg: 0.0}
start: {x: 1.5, y: 1.0, yaw_deg: 0.0}
