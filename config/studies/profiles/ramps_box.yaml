# Ramps up and down with plateaus between them: a press closing at a set pressure rate, holding,
# and relieving. The ramps (100 bar/s up, 100 bar/s down) are within what the pump and the valve
# deliver, so a design should follow them without lag-induced overshoot at their ends.
name: ramps_box
description: ramp 10 -> 60 bar in 0.5 s, hold 0.5 s, ramp to 20 bar in 0.4 s, hold 0.6 s
initial: 1.0e+6
duration: 2.3
segments:
  - {at: 0.3, to: 6.0e+6, ramp: 0.5}
  - {at: 1.3, to: 2.0e+6, ramp: 0.4}
