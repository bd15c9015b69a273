# Case 2 of the paper: a step from 10 bar to 70 bar.
name: violent
description: step 10 -> 70 bar (the paper's case 2, violent)
initial: 1.0e+6        # Pa
duration: 3.0         # s
segments:
  - {at: 0.5, to: 7.0e+6}
