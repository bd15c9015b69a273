# A setpoint above the governor's setpoint_max (250 bar, above the supply): clamped to 190 bar.
name: above_setpoint_max
description: step 10 -> 250 bar (clamped to setpoint_max, 190 bar)
initial: 1.0e+6
duration: 2.5
segments:
  - {at: 0.2, to: 2.5e+7}
