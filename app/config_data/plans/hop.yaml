# Push-off hop from rest on the table (Ryugu): crouch slowly, then extend the legs fast.
name: hop
description: From rest on the table, crouch, push off with all six legs, tuck in flight.
asteroid: ryugu
horizon_s: 10.0
target_radius_m: 1.0
approach:
  clearance_m: 0.0
steps:
  - {posture: crouch, duration_s: 1.0, interpolation: cubic, label: crouch}
  - {posture: reach, duration_s: 0.25, interpolation: linear, label: push off}
  - {posture: tuck, duration_s: 1.0, interpolation: cubic, label: tuck in flight}
