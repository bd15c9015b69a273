# A staircase of four steps of 15 bar, 10 -> 70 bar, each held 1.2 s: the pressure builds in
# stages, as a press does when it forms in steps (a recipe the paper's two cases do not cover).
name: staircase
description: staircase 10 -> 25 -> 40 -> 55 -> 70 bar, 1.2 s per stage
initial: 1.0e+6
duration: 5.3
segments:
  - {at: 0.5, to: 2.5e+6}
  - {at: 1.7, to: 4.0e+6}
  - {at: 2.9, to: 5.5e+6}
  - {at: 4.1, to: 7.0e+6}
