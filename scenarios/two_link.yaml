# The ideal case on the planar two-link arm: the controller's model structure is the plant's
# (all 20 inertial parameters and both viscous coefficients adapted), so the Lyapunov function
# V = 1/2 s'M s + 1/2 theta~' Gamma^-1 theta~ is logged and never increases. Initial estimates
# are 50 % of the truth.
name: two_link
description: Two-link arm, ideal case (full parameterization), V logged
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
    law: gradient
    gamma: {mass: 2.0, first_moment: 0.5, inertia: 0.1, viscous: 0.1}
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}, {amplitude: 0.3, omega: 2.3, phase: 0.4}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}, {amplitude: 0.3, omega: 0.6}]
simulation:
  dt: 1e-3
  duration: 20.0
compare: [computed_torque, pd_gravity]
