# The press's sensors and actuators (config/plant.yaml: pressure_noise_std, measurement_delay,
# command_delay, pressure_resolution; docs/robustness_study.md, "The box's corners and the
# sensors"): every combination of
#   noise       0 or 0.2 bar rms (2e4 Pa)
#   measurement 0, 5 ms or 20 ms late (every reading)
#   command     0 or 2 ms late (both actuators)
#   ADC         ideal or 14 bit over 0-250 bar (250e5 / 2^14 = 1525.9 Pa)
# on the nominal press, three noise sequences each:
#   hydro-press-study config/studies/sensors_pid_ff.yaml --out study_sensors_pid_ff --workers 2
# sensors.yaml on the saturated PID baseline (config/pid_ff.yaml, no governor).
name: sensors_pid_ff
description: the pid_ff baseline (config/pid_ff.yaml) with sensor noise, measurement and command delays and a 14-bit ADC, on case 2 and a staircase
samples: 3                    # noise sequences per grid point
seed: 2026
profiles: [violent, profiles/staircase_box.yaml]
governors: [none]             # pid_ff runs without a governor
params: ../pid_ff.yaml        # control_law pid_ff, governor mode none
noise_seeds: true             # each sample its own noise sequence
uncertainty:
  press_plant.pressure_noise_std: {values: [0.0, 2.0e+4]}         # Pa
  press_plant.measurement_delay: {values: [0.0, 0.005, 0.020]}    # s, whole step periods
  press_plant.command_delay: {values: [0.0, 0.002]}               # s
  press_plant.pressure_resolution: {values: [0.0, 1525.9]}        # Pa
