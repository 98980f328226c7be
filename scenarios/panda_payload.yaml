# Panda picks up an unknown 2 kg box at t = 0 (held at the hand's TCP). The adaptive controller
# adapts only the ten inertial parameters of the link that carries it (panda_link7, hand
# included), starting from the nominal payload-free values; the fixed model (Slotine–Li frozen) on the nominal
# model, with the same Lambda and K_D, is the baseline.
name: panda_payload
description: Panda carrying an unknown 2 kg box, payload-only adaptation vs the fixed model
robot:
  name: panda
payloads:
  - name: box_2kg
    frame: panda_hand_tcp
    mass: 2.0
    com: [0.0, 0.0, 0.04]
    shape: {box: [0.08, 0.08, 0.08]}
    attach: 0.0
controller:
  type: slotine_li
  gains:
    Lambda: 8.0
    K_D: {bandwidth: 20.0}           # K_D = 20 rad/s * M(q0)
  parameterization:
    kind: payload_only              # body: default = the link carrying the first payload
  adaptation:
    law: gradient
    gamma: {mass: 20.0, first_moment: 2.0, inertia: 0.05}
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
