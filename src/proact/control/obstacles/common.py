"""Distances and margins shared by the footprint's and the robot parts' wall rows
(`proact.control.obstacles`)."""

from __future__ import annotations

__all__ = ["DEFAULT_NEAR_DISTANCE", "DIRECTION_EPS", "PREFILTER_MARGIN"]

#: Walls within this clearance (m) of the footprint get a constraint: v_max/κ = 0.8/0.5 with the
#: paper's values, beyond which the constraint cannot bind (`QPParams.obstacle_near_distance`).
DEFAULT_NEAR_DISTANCE = 1.6
#: Below this clearance (m) the normal comes from the minimum-translation direction.
DIRECTION_EPS = 1e-9
#: How far (m) the base may move before the candidate walls are looked up again (0.3 s at 0.8 m/s).
PREFILTER_MARGIN = 0.25
# Slack (m) on the prefilter's bound, far above the rounding of point-to-segment distances.
_PREFILTER_SLACK = 1e-6
