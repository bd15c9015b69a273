# Ramps followed by steps: a ramp to 60 bar, a step to 120, a step down to 20, a ramp to 90 bar.
name: ramp_then_step
description: ramp 10 -> 60 bar, step to 120, step to 20, ramp to 90 bar
initial: 1.0e+6
duration: 3.5
segments:
  - {at: 0.2, to: 6.0e+6, ramp: 0.5}
  - {at: 0.8, to: 1.2e+7}
  - {at: 1.5, to: 2.0e+6}
  - {at: 2.0, to: 9.0e+6, ramp: 0.3}
