# Seed 002 experiment 3: swing-up, three small pushes at A_u rejected by kappa_u, then a large
# push -> recovery -> a second swing-up. The pushes are external torque pulses (a hand on the
# arm): the small ones keep W_u below c_u_exit, the large one does not.
name: seed002-exp3
description: Seed 002 experiment 3 from x0 = [-4.66, 10.82, -1.76, -7.68]; pushes at 11, 13, 15 s (small) and 18 s (large).
duration: 30.0
initial:
  state: [-4.66, 10.82, -1.76, -7.68]
  q: 0
  p: 1
controller:
  # Seed-faithful: seed 002's finite-difference velocity estimate (the reproduction is checked
  # against these jump sequences; the default high-gain observer reproduces the course too).
  observer: { kind: finite_difference, pole: 100.0 }
  design: ../designs/p1-seed002.design.yaml
disturbances:
  - { kind: torque_pulse, at: 11.0, joint: 1, torque: 1.0, duration: 0.05 }
  - { kind: torque_pulse, at: 13.0, joint: 2, torque: 0.1, duration: 0.05 }
  - { kind: torque_pulse, at: 15.0, joint: 2, torque: -0.1, duration: 0.05 }
  - { kind: torque_pulse, at: 18.0, joint: 2, torque: 0.5, duration: 0.05 }
