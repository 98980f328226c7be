# Physically consistent adaptation on Panda: natural gradient in the log-det geometry of the
# pseudo-inertia of panda_link7 (hand included), which carries an unknown small dense 0.3 kg ball.
# The arm starts 0.45 rad off the trajectory on every joint, the plant saturates at the URDF
# effort limits (joints 1 and 3 hit them in the first instants) and the applied torque has 5 %
# noise. The estimates stay a realizable rigid body (pseudo-inertia positive definite) all along;
# the gradient law in the same conditions leaves the physical set within a fraction of a second
# (see docs/adaptation-laws.md, benchmarks/adaptation_laws.py). The controller is saturation
# aware: adaptation freezes on saturated joints.
name: panda_physically_consistent
description: Panda + 0.3 kg ball, physically consistent law, 5 % torque noise, saturation
seed: 1
robot:
  name: panda
  initial_q: [0.45, 0.15, 0.45, -1.55, 0.45, 2.25, 1.25]
payloads:
  - name: ball
    frame: panda_hand_tcp
    mass: 0.3
    com: [0.0, 0.0, 0.04]
    shape: {sphere: 0.02}
plant:
  saturation: true
  torque_noise: 0.05
controller:
  type: slotine_li
  saturation_aware: true
  gains:
    Lambda: 8.0
    K_D: {bandwidth: 25.0}
  parameterization:
    kind: payload_only
  adaptation:
    law: physically_consistent
    gamma: 1.0                   # gamma of the log-det metric (the same for every body)
trajectory:
  type: sines
  offsets: [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]
  sines:
    - [{amplitude: 0.4, omega: 0.6}, {amplitude: 0.2, omega: 1.14, phase: 1.0}]
    - [{amplitude: 0.35, omega: 0.8, phase: 0.3}, {amplitude: 0.175, omega: 1.52, phase: 2.0}]
    - [{amplitude: 0.4, omega: 1.0, phase: 0.6}, {amplitude: 0.2, omega: 1.9, phase: 3.0}]
    - [{amplitude: 0.35, omega: 0.7, phase: 0.9}, {amplitude: 0.175, omega: 1.33, phase: 4.0}]
    - [{amplitude: 0.45, omega: 1.3, phase: 1.2}, {amplitude: 0.225, omega: 2.47, phase: 5.0}]
    - [{amplitude: 0.4, omega: 1.1, phase: 1.5}, {amplitude: 0.2, omega: 2.09, phase: 6.0}]
    - [{amplitude: 0.5, omega: 1.5, phase: 1.8}, {amplitude: 0.25, omega: 2.85, phase: 7.0}]
simulation:
  dt: 1e-3
  duration: 8.0
