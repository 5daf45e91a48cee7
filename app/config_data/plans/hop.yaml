# Push-off hop from rest on the table (Ryugu, escape velocity 0.37 m/s): from stance, all
# six legs stretch down to reach in 1 s (cubic); the robot leaves at about 0.06 m/s.
name: hop
description: From rest on the table, push off with all six legs (stance to reach in 1 s).
asteroid: ryugu
horizon_s: 10.0
target_radius_m: 1.0
approach:
  clearance_m: 0.0
steps:
  - {posture: reach, duration_s: 1.0, interpolation: cubic, label: push off}
