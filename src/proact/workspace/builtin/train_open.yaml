# Human-dyad training layout: an open room, a near-straight route with a gentle lateral offset.
# Stretcher 1.22 m x 0.602 m carried by two people (Freeman et al. 2024); no reference path: it is
# built later from the average of the demonstrated object paths (or planned).
name: train_open
description: >-
  Dyad training layout: open 9 m x 4 m room; the goal is offset 1.2 m sideways from the start,
  so the route is a gentle S of about 6.3 m.
clearance: 0.45
boundary:
  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 9.0, ymax: 4.0}
start: {x: 1.6, y: 1.4, yaw_deg: 0.0}
goal: {x: 7.4, y: 2.6, yaw_deg: 0.0}
