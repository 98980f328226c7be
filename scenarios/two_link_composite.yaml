# Composite adaptation (Slotine & Li 1989) on the planar two-link arm, ideal case: the tracking
# error and the prediction error of the filtered torque model tau_f = W theta (generalized-
# momentum form, no acceleration measured) drive the estimates through a least-squares gain
# P(t) with P(0) = Gamma. Same arm, trajectory, Lambda, K_D and Gamma as two_link.yaml (gradient),
# whose identifiable parameter error is still ~9 % at 20 s; here it is below 1 % within ~3 s.
# V = 1/2 s'M s + 1/2 phi~' P(t)^-1 phi~ is logged and never increases.
name: two_link_composite
description: Two-link arm, composite adaptation (least squares, no forgetting), V logged
robot:
  name: two_link_planar
controller:
  type: slotine_li
  gains:
    Lambda: [6.0, 6.0]
    K_D: [12.0, 4.0]
  parameterization:
    kind: full
  initial_estimates:
    scale: 0.5
  adaptation:
    law: composite
    gamma: {mass: 2.0, first_moment: 0.5, inertia: 0.1, viscous: 0.1}   # P(0)
    composite:
      filter_bandwidth: 10.0     # lambda_f [rad/s]
      weight: 100.0              # R
      forgetting: 0.0            # lambda_0 [1/s]: pure least squares
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}, {amplitude: 0.3, omega: 2.3, phase: 0.4}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}, {amplitude: 0.3, omega: 0.6}]
simulation:
  dt: 1e-3
  duration: 10.0
compare: [fixed_model]
