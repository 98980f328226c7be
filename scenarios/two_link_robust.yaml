# Robust adaptation under sensor noise, 200 s: the two-link arm with noisy q (2 mrad) and
# q_dot (0.1 rad/s) measurements. Plain gradient adaptation drifts: the noise correlates with the
# regressor (the viscous columns are the measured velocity itself), the estimates wander off and
# their norm keeps growing (2.5 -> 5.0 over 200 s, beyond the truth's 3.7). The
# sigma-modification leaks the estimates back to the prior at rate sigma * Gamma and keeps them
# bounded (norm ~2.1 throughout) at the same tracking error. dt = 2 ms (stable for these gains).
name: two_link_robust
description: Two-link arm, gradient + sigma-modification under sensor noise, 200 s
seed: 3
robot:
  name: two_link_planar
plant:
  sensor_noise: {q: 2.0e-3, dq: 0.1}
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
    robust:
      sigma: 0.3                 # [1/s], leak towards the initial estimates
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}]
simulation:
  dt: 2e-3
  duration: 200.0
