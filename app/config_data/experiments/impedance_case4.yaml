# Section 5, case 4 (K < C, both near zero, as in microgravity): the tip speeds up after
# the pulse and then slows down only slowly. The paper used C = 0.1 to keep eq. (3)
# stable; the exact discretization has no such need.
experiment:
  name: impedance_case4
  description: "Impedance case 4, K < C near zero: near free-floating drift."
  duration_s: 6.0           # a drift demo: the poles (time constant 292 s, period 242 s)
                            # need a >= 292 s window and a ~0.9 m excursion, beyond the
                            # arm's workspace; the fit is reported unresolved
  start_height_m: 0.35
  pulse: {start_s: 0.5, duration_s: 0.1, wrench_W: [0, 0, 4, 0, 0, 0]}
controller:
  K: [0.01, 0.01, 0.01, 0.001, 0.001, 0.001]
  C: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
