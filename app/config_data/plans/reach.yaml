# Limb reach while attached: resting on the table, limb 1 swings 30 deg sideways and back
# while the other five hold their stance; nothing holds ASTRO down in Itokawa's gravity, so
# the check is that it does not push itself off (B rises < attach_tolerance_m).
name: reach
description: Resting on the table, limb 1 reaches 30 deg sideways and returns; the others keep stance.
asteroid: itokawa
horizon_s: 10.0
target_radius_m: 0.05
keep_contact: true
attach_tolerance_m: 0.005
approach:
  clearance_m: 0.0
steps:
  - {limbs: {1: [30, 20, 70]}, duration_s: 1.5, interpolation: cubic, label: limb 1 reaches}
  - {hold_s: 2.0, label: hold the reach}
  - {limbs: {1: stance}, duration_s: 1.5, interpolation: cubic, label: limb 1 back}
