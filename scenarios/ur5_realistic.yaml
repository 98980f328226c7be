# UR5 with an unknown 3 kg tool on a realistic plant: Coulomb friction and rotor armature the
# controller's model does not know, torque saturation at the URDF effort limits, 5 % torque
# noise and encoder-like sensor noise (seeded: the same seed gives byte-identical CSVs), and the
# controller sampled at 1 kHz with a zero-order hold. Payload-only adaptation (Coulomb and
# armature unmodeled) against computed torque on the nominal model.
name: ur5_realistic
description: UR5 + 3 kg tool, Coulomb + armature + noise + saturation, sampled at 1 kHz
seed: 7
robot:
  name: ur5
payloads:
  - name: tool_3kg
    frame: tool0
    mass: 3.0
    com: [0.0, 0.02, 0.06]
    shape: {cylinder: [0.04, 0.12]}
plant:
  saturation: true
  coulomb: [3.0, 3.0, 2.0, 0.8, 0.8, 0.8]       # N m
  coulomb_smoothing: 0.02                        # rad/s
  armature: [0.3, 0.3, 0.2, 0.05, 0.05, 0.05]    # kg m^2
  sensor_noise: {q: 1.0e-4, dq: 2.0e-3}          # rad, rad/s
  torque_noise: 0.05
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
  mode: sampled
  control_rate: 1000.0
compare: [computed_torque]
