# A tuning sweep over the drawn presses of robustness_default.yaml: the smooth governor's
# constraint_margin (the fraction of each limit its prediction may use) on case 2, each value
# on the same 100 presses (docs/robustness_study.md):
#   hydro-press-study config/studies/margin_sweep.yaml --out study_margin
name: margin_sweep
description: constraint_margin of the smooth governor on case 2 over the uncertain press
samples: 100
seed: 2026
profiles: [violent]
governors: [smooth]
noise_seeds: true
uncertainty:
  press_plant.pump_flow_gain: {relative: 0.2}
  press_plant.valve_flow_gain: {relative: 0.2}
  press_plant.bulk_modulus: {relative: 0.3}
  press_plant.dead_volume: {relative: 0.3}
  press_plant.contact_stiffness: {relative: 0.3}
  press_plant.leakage_coefficient: {uniform: [0.0, 1.0e-11]}
  press_plant.pressure_noise_std: {uniform: [0.0, 2.0e+4]}
  reference_governor.constraint_margin: {values: [1.0, 0.9, 0.8, 0.7]}   # a grid axis
