# Step 1 of the identification example (docs/identification.md, docs/examples/identify_panda.py):
# excite and log. A Panda carries a 2 kg tool that its URDF does not know (CoM 4 cm out and
# off-axis), on a plant with Coulomb friction, encoder-like sensor noise and 2 % torque noise.
# Computed torque on the nominal model tracks a Fourier excitation (5 harmonics of 0.1 Hz,
# two periods and a second), so trajectory.csv logs q, dq, the applied torque tau and the
# commanded torque tau_cmd at 1 kHz: the log `adaptrack identify` reads.
name: panda_identify_excite
description: Panda + unknown 2 kg tool, Fourier excitation logged for adaptrack identify
seed: 11
robot:
  name: panda
payloads:
  - name: tool_2kg
    frame: panda_hand_tcp
    mass: 2.0
    com: [0.01, -0.02, 0.04]
    shape: {box: [0.08, 0.06, 0.10]}
plant:
  coulomb: [1.0, 1.0, 1.0, 1.0, 0.3, 0.3, 0.1]   # N m
  coulomb_smoothing: 0.1                          # rad/s
  sensor_noise: {q: 1.0e-4, dq: 2.0e-3}           # rad, rad/s
  torque_noise: 0.02
controller:
  type: computed_torque
  gains:
    Lambda: 10.0
    K_D: 1.0
    K_p: 100.0                  # 1/s^2
    K_v: 20.0                   # 1/s
trajectory:
  type: fourier
  base_frequency: 0.1           # Hz: period 10 s
  offsets: [0.0000, 0.0000, 0.0000, -1.5708, 0.0000, 1.8675, 0.0000]
  a:
    - [0.0087, 0.3447, 0.3104, -0.1294, -0.0755]
    - [-0.1356, 0.1465, -0.0144, 0.1920, -0.4750]
    - [0.4789, -0.0295, 0.2080, -0.0417, -0.1159]
    - [0.1269, 0.2260, -0.0555, -0.0419, 0.1880]
    - [-0.1243, -0.2163, 0.0564, -0.0958, -0.2742]
    - [-0.2155, -0.1238, -0.3158, -0.3950, 0.0097]
    - [0.3262, -0.0848, -0.2704, 0.1400, 0.2608]
  b:
    - [-0.0760, 0.1381, 0.2644, -0.0525, -0.2062]
    - [0.0894, 0.0636, 0.2825, -0.3303, -0.1701]
    - [-0.2562, -0.5301, 0.0387, 0.1613, -0.2258]
    - [0.3798, 0.2253, 0.1720, 0.1101, 0.2620]
    - [-0.1902, 0.0877, 0.0861, -0.2524, 0.0496]
    - [-0.0663, 0.2069, -0.1162, -0.0048, 0.0907]
    - [-0.3186, 0.2176, -0.0382, 0.1791, -0.1897]
simulation:
  dt: 1e-3
  duration: 21.0
outputs:
  plots: [tracking, torque]
