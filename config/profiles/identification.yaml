# The identification excitation for hydro-press-identify (docs/identification.md), in the band
# 20..150 bar.  Other bands: hydro-press-identify --make-profile --band LOW HIGH --out FILE.yaml
# (bar; the same sequence scaled; this file is that command's output for --band 20 150).
# Through the governor every actuator command stays inside its limits (24)-(25); 28 s.
#   0.3-6.3 s    24 steps of 20-100 % of the band, up and down in turn, 0.25 s apart: large flows
#                through the valve both ways at its stroke and rate limits, the ram pressed into
#                the workpiece and let back; its ringing after each valve reversal is what tells
#                the flow gains' scale from the compliance
#   6.3-9.3 s    holds of 1 s at the band's ends and middle: only the leakage flows
#   9.3-13.8 s   ramps of 0.5-1.6 band/s up and down: a steady pump flow at three swashplate angles
#   13.8-19.8 s  the 24 steps again, in reverse order
#   19.8-21 s    5 % steps in a pseudo-random order and rhythm: small flows
#   21-28 s      a pressing cycle: the last 25 %, which hydro-press-identify keeps out of the fit
#                (--validation-fraction 0.25) to validate the model on
name: identification
description: 'identification excitation in 20..150 bar: 48 steps of 20-100 % of the band both ways, holds,
  ramps at three rates, 5 % steps, a pressing cycle for validation'
initial: 3300000.0
duration: 28.0
segments:
- {at: 0.3, to: 13700000.0}
- {at: 0.55, to: 3300000.0}
- {at: 0.8, to: 15000000.0}
- {at: 1.05, to: 2000000.0}
- {at: 1.3, to: 12400000.0}
- {at: 1.55, to: 4600000.0}
- {at: 1.8, to: 14350000.0}
- {at: 2.05, to: 2650000.0}
- {at: 2.3, to: 11100000.0}
- {at: 2.55, to: 5900000.0}
- {at: 2.8, to: 15000000.0}
- {at: 3.05, to: 3300000.0}
- {at: 3.3, to: 9800000.0}
- {at: 3.55, to: 2000000.0}
- {at: 3.8, to: 13700000.0}
- {at: 4.05, to: 7200000.0}
- {at: 4.3, to: 15000000.0}
- {at: 4.55, to: 2000000.0}
- {at: 4.8, to: 8500000.0}
- {at: 5.05, to: 13050000.0}
- {at: 5.3, to: 3950000.0}
- {at: 5.55, to: 11750000.0}
- {at: 5.8, to: 5250000.0}
- {at: 6.05, to: 13700000.0}
- {at: 6.3, to: 2000000.0}
- {at: 7.3, to: 15000000.0}
- {at: 8.3, to: 8500000.0}
- {at: 9.3, to: 13700000.0, ramp: 1.5}
- {at: 11.3, to: 3300000.0, ramp: 1.0}
- {at: 12.8, to: 12400000.0, ramp: 0.5}
- {at: 13.8, to: 13700000.0}
- {at: 14.05, to: 5250000.0}
- {at: 14.3, to: 11750000.0}
- {at: 14.55, to: 3950000.0}
- {at: 14.8, to: 13050000.0}
- {at: 15.05, to: 8500000.0}
- {at: 15.3, to: 2000000.0}
- {at: 15.55, to: 15000000.0}
- {at: 15.8, to: 7200000.0}
- {at: 16.05, to: 13700000.0}
- {at: 16.3, to: 2000000.0}
- {at: 16.55, to: 9800000.0}
- {at: 16.8, to: 3300000.0}
- {at: 17.05, to: 15000000.0}
- {at: 17.3, to: 5900000.0}
- {at: 17.55, to: 11100000.0}
- {at: 17.8, to: 2650000.0}
- {at: 18.05, to: 14350000.0}
- {at: 18.3, to: 4600000.0}
- {at: 18.55, to: 12400000.0}
- {at: 18.8, to: 2000000.0}
- {at: 19.05, to: 15000000.0}
- {at: 19.3, to: 3300000.0}
- {at: 19.55, to: 13700000.0}
- {at: 19.8, to: 9150000.0}
- {at: 19.9, to: 8500000.0}
- {at: 20.1, to: 7850000.0}
- {at: 20.2, to: 8500000.0}
- {at: 20.3, to: 9150000.0}
- {at: 20.5, to: 7850000.0}
- {at: 20.7, to: 8500000.0}
- {at: 20.8, to: 9150000.0}
- {at: 21.0, to: 11100000.0, ramp: 1.0}
- {at: 22.5, to: 13050000.0}
- {at: 23.5, to: 6550000.0}
- {at: 24.5, to: 14350000.0, ramp: 0.5}
- {at: 25.5, to: 2650000.0}
- {at: 26.5, to: 8500000.0}
