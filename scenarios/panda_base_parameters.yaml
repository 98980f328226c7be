# Panda carrying a 1.5 kg payload, adapting the base parameters: the minimal identifiable
# combinations of all 77 parameters (70 inertial + 7 viscous), computed numerically from the
# regressor (50 of them; summary.json lists each with its terms, and the unidentifiable ones).
# The controller's model is exact for any payload (a payload only changes base parameters), and
# the estimates start at 70 % of the nominal base values. Compare panda_full.yaml, which adapts
# all 70 inertial parameters, most of which the motion cannot see.
name: panda_base_parameters
description: Panda + 1.5 kg payload, base-parameter adaptation (50 of 77)
robot:
  name: panda
payloads:
  - name: sphere_1.5kg
    frame: panda_hand_tcp
    mass: 1.5
    com: [0.0, 0.0, 0.03]
    shape: {sphere: 0.05}
controller:
  type: slotine_li
  gains:
    Lambda: 8.0
    K_D: {bandwidth: 20.0}
  parameterization:
    kind: base
    friction: true
  initial_estimates:
    scale: 0.7
  adaptation:
    law: gradient
    gamma: {mass: 5.0, first_moment: 0.5, inertia: 0.02, viscous: 0.01}
trajectory:
  type: sines
  offsets: [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]
  sines:
    - [{amplitude: 0.5, omega: 0.9}]
    - [{amplitude: 0.4, omega: 1.1, phase: 0.5}]
    - [{amplitude: 0.4, omega: 0.7, phase: 1.0}]
    - [{amplitude: 0.4, omega: 1.3, phase: 1.5}]
    - [{amplitude: 0.5, omega: 1.0, phase: 2.0}]
    - [{amplitude: 0.4, omega: 1.2, phase: 2.5}]
    - [{amplitude: 0.5, omega: 1.5, phase: 3.0}]
simulation:
  dt: 1e-3
  duration: 20.0
compare: [fixed_model]
