# To the governor's setpoint_max (190 bar, 10 bar below the supply) and back to 50 bar.
name: setpoint_max
description: step 10 -> 190 bar (setpoint_max), then 50 bar
initial: 1.0e+6
duration: 3.0
segments:
  - {at: 0.2, to: 1.9e+7}
  - {at: 1.5, to: 5.0e+6}
