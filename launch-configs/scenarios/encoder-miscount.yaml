# An encoder miscount that only the reset path repairs: while the arm hangs at rest the shoulder
# encoder loses 150 counts (0.19 rad). The rest catch then holds the wrong "rest", the throw up
# never starts (W_r stays above c_r_to_u), the stuck detector (rule 10) calls the calibration
# (q = 4), the angles are re-zeroed (rule 9) and the swing-up follows.
name: encoder-miscount
description: Shoulder encoder miscount of 150 counts at rest, repaired by reset/calibration.
duration: 40.0
initial:
  state: [3.14159265358979, 0.0, 0.0, 0.0]
  q: -2
  p: 1
controller:
  design: ../designs/p1.design.yaml
disturbances:
  - { kind: encoder_offset, at: 0.0, joint: 1, counts: 150 }
