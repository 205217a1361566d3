# Seed 002 experiment 4: catch at A_r, a throw disturbed by a push so that its timer expires,
# recovery, a second throw, caught. The push is an elbow torque pulse 1.4 s into the throw.
name: seed002-exp4
description: Seed 002 experiment 4 from x0 = [1.30, -6.52, -2.99, 17.38]; push during the first throw at 5.0 s.
duration: 20.0
initial:
  state: [1.30, -6.52, -2.99, 17.38]
  q: 0
  p: 1
controller:
  # Seed-faithful: seed 002's finite-difference velocity estimate (the reproduction is checked
  # against these jump sequences; the default high-gain observer reproduces the course too).
  observer: { kind: finite_difference, pole: 100.0 }
  design: ../designs/p1-seed002.design.yaml
disturbances:
  - { kind: torque_pulse, at: 5.0, joint: 2, torque: 0.6, duration: 0.1 }
