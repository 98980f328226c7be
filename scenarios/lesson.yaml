# The lesson's numerical experiment (Chapter 18, Lesson 4) on robots/lesson_link.urdf:
#   2.5 q'' + 0.8 q' + 5 sin q = tau, adapted [J, b, h] from [1.2, 0.2, 2.0],
#   q_d = 0.6 sin 0.5t + 0.2 sin 1.2t, lambda = 3, k_s = 8, Gamma = diag(2, 1, 1.5), RK4, 1 ms, 20 s.
# Expected: tracking RMSE 0.034508 rad, final [J, b, h] = [0.901339, 0.344138, 3.065208].
name: lesson
description: Single rotary link with unknown inertia, damping and gravity coefficient
robot:
  name: lesson_link
  initial_q: [0.0]
  initial_dq: [0.0]
controller:
  type: slotine_li
  gains:
    Lambda: 3.0
    K_D: 8.0
  parameterization:
    kind: lumped
    combinations:
      J: {link.I_yy: 1.0}          # inertia about the joint axis [kg m^2]
      b: {joint.viscous: 1.0}      # viscous friction [N m s/rad]
      h: {link.mc_z: -9.81}        # h = m g l = -g (m c_z) [N m]
  initial_estimates:
    values: {J: 1.2, b: 0.2, h: 2.0}
  adaptation:
    law: gradient
    gamma: [2.0, 1.0, 1.5]
trajectory:
  type: sines
  sines:
    - [{amplitude: 0.6, omega: 0.5}, {amplitude: 0.2, omega: 1.2}]
simulation:
  dt: 1e-3
  duration: 20.0
outputs:
  lesson_csv: true
  plots: [tracking, estimates]     # the lesson's own two figures (`run --plots`: all seven)
