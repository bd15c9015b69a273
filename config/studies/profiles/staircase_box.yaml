# A staircase up and down, 0.4 s per stage: three steps up of 15-20 bar, then two down. Short
# plateaus: each step must be over (no overshoot, no offset) before the next one starts.
name: staircase_box
description: staircase 10 -> 25 -> 45 -> 65 -> 40 -> 15 bar, 0.4 s per stage
initial: 1.0e+6
duration: 2.4
segments:
  - {at: 0.4, to: 2.5e+6}
  - {at: 0.8, to: 4.5e+6}
  - {at: 1.2, to: 6.5e+6}
  - {at: 1.6, to: 4.0e+6}
  - {at: 2.0, to: 1.5e+6}
