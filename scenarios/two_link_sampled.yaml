# two_link.yaml's ideal case run as a digital controller: the Slotine-Li law (and its gradient
# adaptation, integrated by explicit Euler over each period with the measurements frozen) runs
# at 1 kHz with a zero-order hold; the plant is integrated by RK4 in 1 ms steps. The tracking
# RMSE matches the continuous run within 1 %. At a rate too low for the gains the sampled loop
# goes unstable, and the run stops with "simulation diverged" (exit code 3):
#   adaptrack run scenarios/two_link_sampled.yaml --set simulation.control_rate=50
name: two_link_sampled
description: Two-link arm, Slotine-Li sampled at 1 kHz with zero-order hold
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
  mode: sampled
  control_rate: 1000.0          # Hz; 1/f_c must be a multiple of dt
  adaptation_integrator: euler
