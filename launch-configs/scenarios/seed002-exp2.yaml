# Seed 002 experiment 2: from A_ur, throw down -> catch at A_r -> throw up -> catch at A_u.
name: seed002-exp2
description: Seed 002 experiment 2 from A_ur = [0, 0, pi, 0], q0 = 0, p0 = 1.
duration: 12.0
initial:
  state: [0.0, 0.0, 3.14159265358979, 0.0]
  q: 0
  p: 1
controller:
  # Seed-faithful: seed 002's finite-difference velocity estimate (the reproduction is checked
  # against these jump sequences; the default high-gain observer reproduces the course too).
  observer: { kind: finite_difference, pole: 100.0 }
  design: ../designs/p1-seed002.design.yaml
