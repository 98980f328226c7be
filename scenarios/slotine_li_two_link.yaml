# Slotine & Li's two-link example (Applied Nonlinear Control, ch. 9; IJRR 1987), from the book:
# the arm's physical parameters are in robots/slotine_li_two_link.urdf (horizontal plane), the
# controller adapts the book's four lumped parameters a1..a4 with a diagonal Gamma from a(0) = 0,
# and the baselines are computed torque and PD on a model with 50 % of every inertial parameter.
#   a1 = I1 + m1 lc1^2 + Ie + me lce^2 + me l1^2   (link1.I_zz + link2.I_zz + l1^2 link2.m, l1 = 1)
#   a2 = Ie + me lce^2                              (link2.I_zz: it enters a1 and a2)
#   a3 = me l1 lce cos(delta_e)                     (l1 * link2.mc_x)
#   a4 = me l1 lce sin(delta_e)                     (-l1 * link2.mc_y, the book's sign of delta_e)
# (Pinocchio's inertias are about each joint's frame, so link.I_zz already holds I + m lc^2.)
name: slotine_li_two_link
description: Slotine & Li's two-link example (a1..a4 from zero) against computed torque and PD on a 50 % model
robot:
  name: slotine_li_two_link
controller:
  type: slotine_li
  gains:
    Lambda: 20.0
    K_D: 100.0
  parameterization:
    kind: lumped
    combinations:
      a1: {link1.I_zz: 1.0, link2.I_zz: 1.0, link2.m: 1.0}
      a2: {link2.I_zz: 1.0}
      a3: {link2.mc_x: 1.0}
      a4: {link2.mc_y: -1.0}
  initial_estimates:
    values: {a1: 0.0, a2: 0.0, a3: 0.0, a4: 0.0}
  adaptation:
    law: gradient
    gamma: [0.03, 0.05, 0.1, 0.3]
trajectory:
  # q_d = (30 deg, 45 deg) (1 - cos 2 pi t): offset + amplitude sin(2 pi t - pi/2)
  type: sines
  offsets: [0.5235987755982988, 0.7853981633974483]
  sines:
    - [{amplitude: 0.5235987755982988, omega: 6.283185307179586, phase: -1.5707963267948966}]
    - [{amplitude: 0.7853981633974483, omega: 6.283185307179586, phase: -1.5707963267948966}]
simulation:
  dt: 1e-3
  duration: 3.0
compare:
  - {type: computed_torque, name: computed_torque_50, model: {scaled: 0.5}}
  - {type: pd, name: pd_50, model: {scaled: 0.5}}
