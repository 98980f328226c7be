# Panda with an unknown box payload of 16 masses from 0.5 to 4 kg: payload-only Slotine-Li
# adaptation against the fixed model (Slotine-Li frozen) on the nominal model (scenarios/panda_payload.yaml),
# 10 s per run. `adaptrack sweep panda_payload_mass` (or the file's path) writes
# out/sweeps/panda_payload_mass/results.csv (one row per mass) and
# rmse_last5_vs_payloads_0_mass.png in the current folder.
name: panda_payload_mass
description: Last-5-s tracking RMSE against payload mass, adaptive vs the fixed model
base: ../panda_payload.yaml
set:
  simulation.duration: 10.0
grid:
  payloads.0.mass: {linspace: [0.5, 4.0, 16]}
outputs:                           # folder: default out/sweeps/panda_payload_mass in the cwd
  plots:
    - {x: payloads.0.mass, y: rmse_last5}
    - {x: payloads.0.mass, y: max_abs_error}
