# Soft landing on Itokawa: ASTRO crouches (wide and low) before touchdown, so the feet meet
# the table spread out and the softer knees take the impact.
name: soft_landing
description: Approach at 3 cm/s, crouch before touchdown, hold the crouch after landing.
asteroid: itokawa
horizon_s: 10.0
target_radius_m: 0.25
approach:
  velocity_m_s: [0.0, 0.0, -0.03]
  attitude_rpy_deg: [0.0, 0.0, 0.0]
  angular_velocity_rad_s: [0.0, 0.0, 0.0]
  clearance_m: 0.02
steps:
  - {posture: crouch, duration_s: 0.4, interpolation: cubic, label: pre-landing crouch}
  - {hold_s: 9.6, label: hold the crouch through touchdown}
