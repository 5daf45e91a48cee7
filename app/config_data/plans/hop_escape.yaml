# The hop of hop.yaml pushed 3x faster (stance to reach in 0.3 s: about 0.3 m/s) on
# Itokawa, whose escape velocity is 0.17 m/s: the robot would leave the asteroid for good.
# Its preview must be a no-go, for that reason.
name: hop_escape
description: A push-off faster than Itokawa's escape velocity (must be refused).
asteroid: itokawa
horizon_s: 10.0
target_radius_m: 1.0
approach:
  clearance_m: 0.0
steps:
  - {posture: reach, duration_s: 0.3, interpolation: cubic, label: hard push off}
