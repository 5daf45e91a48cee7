# The hop of hop.yaml, pushed harder, on Itokawa (escape velocity 0.17 m/s): the robot
# would leave the asteroid for good. Its preview must be a no-go.
name: hop_escape
description: A push-off faster than Itokawa's escape velocity (must be refused).
asteroid: itokawa
horizon_s: 10.0
target_radius_m: 1.0
approach:
  clearance_m: 0.0
steps:
  - {posture: crouch, duration_s: 1.0, interpolation: cubic, label: crouch}
  - {posture: reach, duration_s: 0.15, interpolation: linear, label: hard push off}
  - {posture: tuck, duration_s: 1.0, interpolation: cubic, label: tuck in flight}
