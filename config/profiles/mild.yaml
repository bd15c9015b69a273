# Case 1 of the paper: a step from 10 bar to 30 bar.
name: mild
description: step 10 -> 30 bar (the paper's case 1, mild)
initial: 1.0e+6        # Pa
duration: 3.0         # s
segments:
  - {at: 0.5, to: 3.0e+6}          # Pa: a step (no ramp)
