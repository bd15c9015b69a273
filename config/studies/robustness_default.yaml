# Robustness of the package's default design
# over the press uncertainty a press builder meets (docs/robustness_study.md):
#   hydro-press-study config/studies/robustness_default.yaml --out study_default
# The controller and the governor keep their nominal model; only the true press is drawn.
name: robustness_default
description: the package's default design on the paper's cases and a staircase, over pump and valve gain +-20 %, bulk modulus, dead volume and load stiffness +-30 %, leakage and sensor noise
samples: 200                  # draws per governor and profile
seed: 2026
profiles: [violent, mild, profiles/staircase.yaml]
governors: [smooth, nominal]
# params: none: the package's default design (config/*.yaml)
noise_seeds: true             # each draw has its own sensor noise
uncertainty:
  press_plant.pump_flow_gain: {relative: 0.2}      # k_p: displacement and volumetric efficiency
  press_plant.valve_flow_gain: {relative: 0.2}     # k_q: valve sizing, spool wear
  press_plant.bulk_modulus: {relative: 0.3}        # beta_e: entrained air, oil temperature
  press_plant.dead_volume: {relative: 0.3}         # V01: hoses, stroke at contact
  press_plant.contact_stiffness: {relative: 0.3}   # workpiece and frame (the load stiffness)
  press_plant.leakage_coefficient: {uniform: [0.0, 1.0e-11]}  # up to 4.2 l/min at 70 bar
  press_plant.pressure_noise_std: {uniform: [0.0, 2.0e+4]}    # a sensor of up to 0.2 bar rms
