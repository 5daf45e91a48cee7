# Push-off hop from rest on the table (Ryugu, escape velocity 0.37 m/s): crouch slowly,
# extend back to stance in 0.6 s (about 0.09 m/s), tuck in flight.
name: hop
description: From rest on the table, crouch, push off with all six legs, tuck in flight.
asteroid: ryugu
horizon_s: 10.0
target_radius_m: 1.0
approach:
  clearance_m: 0.0
steps:
  - {posture: crouch, duration_s: 1.0, interpolation: cubic, label: crouch}
  - {posture: stance, duration_s: 0.6, interpolation: linear, label: push off}
  - {posture: tuck, duration_s: 1.0, interpolation: cubic, label: tuck in flight}
