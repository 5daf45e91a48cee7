# Limb reach while attached: resting on the table, limb 1 reaches out and comes back while
# the other five hold their stance.
name: reach
description: Resting on the table, limb 1 reaches and returns; the others keep stance.
asteroid: itokawa
horizon_s: 10.0
target_radius_m: 0.05
approach:
  clearance_m: 0.0
steps:
  - {limbs: {1: [30, -30, 20]}, duration_s: 1.5, interpolation: cubic, label: limb 1 reaches}
  - {hold_s: 2.0, label: hold the reach}
  - {limbs: {1: stance}, duration_s: 1.5, interpolation: cubic, label: limb 1 back}
