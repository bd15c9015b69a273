# A pressing cycle: build up, hold, ramp to forming pressure, hold, release.
name: press_cycle
description: steps and ramps 10 -> 40 -> 120 (ramp) -> 20 bar
initial: 1.0e+6
duration: 6.0
segments:
  - {at: 0.5, to: 4.0e+6}
  - {at: 2.0, to: 1.2e+7, ramp: 1.0}    # ramp over 1 s
  - {at: 4.5, to: 2.0e+6}
