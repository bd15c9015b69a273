# A small study to try the tool (a minute on two cores): the paper's two cases, the smooth
# governor, pump and valve gains +-20 %.
#   hydro-press-study config/studies/quick.yaml --out study_quick
name: quick
description: the paper's cases with the pump and valve gains drawn +-20 %
samples: 20
seed: 1
profiles: [violent, mild]
governors: [smooth]
uncertainty:
  press_plant.pump_flow_gain: {relative: 0.2}
  press_plant.valve_flow_gain: {relative: 0.2}
