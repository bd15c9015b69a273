# robustness_box.yaml on the paper's design (config/paper.yaml):
#   hydro-press-study config/studies/robustness_box_paper.yaml --out study_box_paper --workers 2
name: robustness_box_paper
description: the paper's design on the 64 corners of the declared box, case 2, a staircase and ramps
samples: 1
seed: 2026
profiles: [violent, profiles/staircase_box.yaml, profiles/ramps_box.yaml]
governors: [smooth]
params: ../paper.yaml
uncertainty:
  press_plant.pump_flow_gain: {values: [5.248e-3, 7.872e-3]}
  press_plant.valve_flow_gain: {values: [1.4256e-4, 2.1384e-4]}
  press_plant.bulk_modulus: {values: [7.0e+8, 1.3e+9]}
  press_plant.dead_volume: {values: [3.801e-3, 7.059e-3]}
  press_plant.contact_stiffness: {values: [1.4e+8, 2.6e+8]}
  press_plant.leakage_coefficient: {values: [0.0, 2.8e-11]}
