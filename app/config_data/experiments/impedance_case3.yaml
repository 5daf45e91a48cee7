# Section 5, case 3 (K << C): velocity rises and is damped back to zero quickly; the
# position changes a little and creeps back slowly.
experiment:
  name: impedance_case3
  description: "Impedance case 3, K << C: overdamped, the tip barely moves."
  duration_s: 32.0          # the slow pole's time constant is 29.8 s (m 14.62 kg, K 2, C 60):
                            # a 31.4 s free window resolves it (app.analysis.response)
  start_height_m: 0.35
  reference: false          # a free body is no reference for a virtual spring
  pulse: {start_s: 0.5, duration_s: 0.1, wrench_W: [0, 0, 8, 0, 0, 0]}
controller:
  K: [2, 2, 2, 0.2, 0.2, 0.2]
  C: [60, 60, 60, 6, 6, 6]
