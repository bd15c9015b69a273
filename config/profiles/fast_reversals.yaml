# Fast reversals: large steps up and down every 0.1-0.15 s, then 60 bar.
name: fast_reversals
description: steps 10 -> 80 -> 15 -> 90 -> 10 -> 150 -> 5 -> 60 bar within 0.8 s
initial: 1.0e+6
duration: 2.5
segments:
  - {at: 0.2, to: 8.0e+6}
  - {at: 0.35, to: 1.5e+6}
  - {at: 0.5, to: 9.0e+6}
  - {at: 0.62, to: 1.0e+6}
  - {at: 0.75, to: 1.5e+7}
  - {at: 0.85, to: 5.0e+5}
  - {at: 1.0, to: 6.0e+6}
