# The corners of the declared press box (docs/robustness_study.md, "The box's corners and the
# sensors"): every combination of the extreme values, 2^6 = 64 presses, one run each:
#   hydro-press-study config/studies/robustness_box.yaml --out study_box --workers 2
# The controller and the governor keep their nominal model; only the true press changes.
# For another design, copy this file and set params: (as hydro-press-sim --params).
name: robustness_box
description: the 64 corners of the declared box (pump and valve gain +-20 %, bulk modulus, dead volume and load stiffness +-30 %, leakage 0 or 2.8e-11) on case 2, a staircase and ramps
samples: 1                    # one run per corner: the grid is the study
seed: 2026
profiles: [violent, profiles/staircase_box.yaml, profiles/ramps_box.yaml]
governors: [smooth]
# params: none: the package's default design (config/*.yaml); robustness_box_paper.yaml: the paper's
uncertainty:                  # corner values: nominal x (1 -+ r), nominal from config/plant.yaml
  press_plant.pump_flow_gain: {values: [5.248e-3, 7.872e-3]}     # k_p 6.56e-3 -+20 %
  press_plant.valve_flow_gain: {values: [1.4256e-4, 2.1384e-4]}  # k_q 1.782e-4 -+20 %
  press_plant.bulk_modulus: {values: [7.0e+8, 1.3e+9]}           # beta_e 1e9 -+30 %
  press_plant.dead_volume: {values: [3.801e-3, 7.059e-3]}        # V01 5.43e-3 -+30 %
  press_plant.contact_stiffness: {values: [1.4e+8, 2.6e+8]}      # load 2e8 N/m -+30 %
  press_plant.leakage_coefficient: {values: [0.0, 2.8e-11]}      # none, or 12 l/min at 70 bar
