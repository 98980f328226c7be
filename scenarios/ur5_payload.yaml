# UR5 carrying an unknown 3 kg tool at its flange (tool0), payload-only adaptation of the wrist
# link that carries it, against the fixed model (Slotine–Li frozen) on the nominal model with the same gains.
name: ur5_payload
description: UR5 with an unknown 3 kg tool, payload-only adaptation vs the fixed model
robot:
  name: ur5
payloads:
  - name: tool_3kg
    frame: tool0
    mass: 3.0
    com: [0.0, 0.02, 0.06]
    shape: {cylinder: [0.04, 0.12]}
controller:
  type: slotine_li
  gains:
    Lambda: 8.0
    K_D: {bandwidth: 20.0}
  parameterization:
    kind: payload_only
  adaptation:
    law: gradient
    gamma: {mass: 20.0, first_moment: 2.0, inertia: 0.05}
trajectory:
  type: sines
  offsets: [0.0, -1.2, 1.4, -1.5, -1.57, 0.0]
  sines:
    - [{amplitude: 0.6, omega: 0.8}]
    - [{amplitude: 0.4, omega: 1.0, phase: 0.5}]
    - [{amplitude: 0.5, omega: 1.2, phase: 1.0}]
    - [{amplitude: 0.5, omega: 1.4, phase: 1.5}]
    - [{amplitude: 0.5, omega: 1.1, phase: 2.0}]
    - [{amplitude: 0.6, omega: 1.6, phase: 2.5}]
simulation:
  dt: 1e-3
  duration: 20.0
compare: [fixed_model]
