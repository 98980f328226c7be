# Panda with every inertial parameter of every link adapted (70 parameters; viscous friction
# held at the URDF's values), starting from estimates at 70 % of the nominal URDF. The plant
# carries a 1.5 kg payload. The tracking converges; most individual estimates do not reach the
# truth, because only base combinations of the 70 are excited by the motion.
name: panda_full
description: Panda, all link inertial parameters adapted from 70 % of nominal, 1.5 kg payload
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
    kind: full
    friction: false
  initial_estimates:
    scale: 0.7
  adaptation:
    law: gradient
    gamma: {mass: 5.0, first_moment: 0.5, inertia: 0.02}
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
