# The paper's Fig. 8: ASTRO lands on a flat table at about 0.13 m/s, impact near 3.2 s.
experiment:
  name: astro_landing
  description: ASTRO approaches a flat table at 0.13 m/s and lands on its compliant limbs.
  duration_s: 6.0
  start_height_m: 0.42         # 0.13 m/s * ~3.2 s of flight
  landing_velocity_m_s: 0.13
surface:                       # a softer, damped mat: reference rebound ~0.07 m/s (Fig. 8)
  stiffness_N_m: 10000.0
  damping_Ns_m: 535.0          # zeta = c / (2 sqrt(K M)) = 0.7 for the 14.62 kg emulated body:
                               # reference rebound 0.071 m/s from 0.13 m/s (e = 0.548)
controller:
  K: [0, 0, 0, 0, 0, 0]
  C: [0, 0, 0, 0, 0, 0]
  delay_compensation:
    mode: predictor            # contact-force prediction over the sensor delay
