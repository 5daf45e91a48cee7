# Soft landing on Eros (where NEAR Shoemaker touched down): ASTRO crouches (wide and low)
# before touchdown, so the feet meet the table spread out, and holds the crouch. Eros's
# gravity (6e-3 m/s^2) brings a rebound back within seconds, near where it touched.
name: soft_landing
description: Approach at 3 cm/s, crouch before touchdown, hold the crouch after landing.
asteroid: eros
horizon_s: 10.0
delay_compensation: predictor   # as the landing presets: the contact force predicted over the
                                # sensor delay (with `lead` the rebound is ~6 % livelier)
target_radius_m: 0.25
approach:
  velocity_m_s: [0.0, 0.0, -0.03]
  attitude_rpy_deg: [0.0, 0.0, 0.0]
  angular_velocity_rad_s: [0.0, 0.0, 0.0]
  clearance_m: 0.02
steps:
  - {posture: crouch, duration_s: 0.4, interpolation: cubic, label: pre-landing crouch}
  - {hold_s: 9.6, label: hold the crouch through touchdown}
