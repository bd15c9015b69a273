# The press's sensors and actuators (config/plant.yaml: pressure_noise_std, measurement_delay,
# command_delay, pressure_resolution; docs/robustness_study.md, "The box's corners and the
# sensors"): every combination of
#   noise       0 or 0.2 bar rms (2e4 Pa)
#   measurement 0, 5 ms or 20 ms late (every reading)
#   command     0 or 2 ms late (both actuators)
#   ADC         ideal or 14 bit over 0-250 bar (250e5 / 2^14 = 1525.9 Pa)
# on the nominal press, three noise sequences each:
#   hydro-press-study config/studies/sensors.yaml --out study_sensors --workers 2
# For another design, copy this file and set params: (as hydro-press-sim --params).
name: sensors
description: the default design with sensor noise, measurement and command delays and a 14-bit ADC, on case 2 and a staircase
samples: 3                    # noise sequences per grid point
seed: 2026
profiles: [violent, profiles/staircase_box.yaml]
governors: [smooth]
# params: none: the package's default design (config/*.yaml); sensors_paper.yaml: the paper's
noise_seeds: true             # each sample its own noise sequence
uncertainty:
  press_plant.pressure_noise_std: {values: [0.0, 2.0e+4]}         # Pa
  press_plant.measurement_delay: {values: [0.0, 0.005, 0.020]}    # s, whole step periods
  press_plant.command_delay: {values: [0.0, 0.002]}               # s
  press_plant.pressure_resolution: {values: [0.0, 1525.9]}        # Pa
