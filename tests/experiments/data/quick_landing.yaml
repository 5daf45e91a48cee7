# A short landing for the execution tests: 10 cm/s from 1 cm on Eros, a crouch on contact.
name: quick_landing
description: Approach at 10 cm/s, crouch while touching down (a 1 s test plan).
asteroid: eros
horizon_s: 1.0
target_radius_m: 0.25
approach:
  velocity_m_s: [0.0, 0.0, -0.1]
  clearance_m: 0.01
steps:
  - {posture: crouch, duration_s: 0.2, interpolation: cubic, label: crouch}
  - {hold_s: 0.8, label: hold}
