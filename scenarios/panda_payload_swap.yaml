# Panda runs payload-free for 4 s, picks up an unknown 1 kg box, and at 14 s swaps it for a
# heavier 3 kg cylinder with an offset centre of mass. Payload-only adaptation of panda_link7;
# the fixed model (Slotine–Li frozen) on the nominal model (same Lambda, K_D) is the baseline. The summary reports
# the RMSE per phase: tracking recovers after each event.
name: panda_payload_swap
description: Panda picks up a 1 kg box at 4 s, swaps it for a 3 kg cylinder at 14 s
robot:
  name: panda
payloads:
  - name: box_1kg
    frame: panda_hand_tcp
    mass: 1.0
    com: [0.0, 0.0, 0.04]
    shape: {box: [0.08, 0.08, 0.08]}
    attach: 4.0
    detach: 14.0
  - name: cylinder_3kg
    frame: panda_hand_tcp
    mass: 3.0
    com: [0.02, 0.0, 0.06]
    shape: {cylinder: [0.04, 0.12]}
    attach: 14.0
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
  duration: 26.0
compare: [fixed_model]
