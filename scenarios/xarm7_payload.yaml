# UFactory xArm7 with an unknown 1.5 kg gripper load at its last link, payload-only adaptation,
# compared with computed torque and PD + gravity on the nominal model.
name: xarm7_payload
description: xArm7 with an unknown 1.5 kg load, payload-only adaptation vs two baselines
robot:
  name: xarm7
payloads:
  - name: load_1.5kg
    frame: link7
    mass: 1.5
    com: [0.0, 0.0, 0.05]
    shape: {box: [0.06, 0.06, 0.1]}
controller:
  type: slotine_li
  gains:
    Lambda: 8.0
    K_D: {bandwidth: 15.0}
  parameterization:
    kind: payload_only
  adaptation:
    law: gradient
    gamma: {mass: 20.0, first_moment: 2.0, inertia: 0.05}
trajectory:
  type: sines
  offsets: [0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0]
  sines:
    - [{amplitude: 0.5, omega: 0.9}]
    - [{amplitude: 0.3, omega: 1.1, phase: 0.5}]
    - [{amplitude: 0.4, omega: 0.7, phase: 1.0}]
    - [{amplitude: 0.4, omega: 1.3, phase: 1.5}]
    - [{amplitude: 0.5, omega: 1.0, phase: 2.0}]
    - [{amplitude: 0.4, omega: 1.2, phase: 2.5}]
    - [{amplitude: 0.5, omega: 1.5, phase: 3.0}]
simulation:
  dt: 1e-3
  duration: 20.0
compare: [computed_torque, pd_gravity]
