# The paper's Fig. 6: a rigid probe hits an elastic surface; the rebound velocity should
# stay within 10-15 % of the approach velocity.
experiment:
  name: velocity_profile
  description: A rigid probe on the sensor hits an elastic surface at 0.1 m/s.
  duration_s: 4.0
  start_height_m: 0.15
  landing_velocity_m_s: 0.1
robot:
  payload: probe
surface:
  stiffness_N_m: 3000.0        # an elastic pad (assumption)
  top_mass_kg: 0.1             # a light plate on it (assumption)
  damping_Ns_m: 19.0           # zeta = c / (2 sqrt(K M)) = 0.05 for the 12 kg emulated probe:
                               # e = 0.855 ideal
controller:
  K: [0, 0, 0, 0, 0, 0]
  C: [0, 0, 0, 0, 0, 0]
  delay_compensation:
    mode: predictor            # contact-force prediction over the sensor delay
