# A staircase up and down: 20 bar steps every 0.3 s, 10 -> 130 -> 10 bar.
name: staircase
description: 20 bar steps every 0.3 s, 10 -> 130 -> 10 bar
initial: 1.0e+6
duration: 4.0
segments:
  - {at: 0.3, to: 3.0e+6}
  - {at: 0.6, to: 5.0e+6}
  - {at: 0.9, to: 7.0e+6}
  - {at: 1.2, to: 9.0e+6}
  - {at: 1.5, to: 1.1e+7}
  - {at: 1.8, to: 1.3e+7}
  - {at: 2.1, to: 1.1e+7}
  - {at: 2.4, to: 9.0e+6}
  - {at: 2.7, to: 7.0e+6}
  - {at: 3.0, to: 5.0e+6}
  - {at: 3.3, to: 1.0e+6}
