# Seed 002 experiment 1: recovery -> catch at A_r -> throw -> catch at A_u.
name: seed002-exp1
description: Seed 002 experiment 1 from x0 = [-0.96, -9.68, 1.12, 12.5], q0 = 0, p0 = 1.
duration: 15.0
initial:
  state: [-0.96, -9.68, 1.12, 12.5]
  q: 0
  p: 1
controller:
  # Seed-faithful: seed 002's finite-difference velocity estimate (the reproduction is checked
  # against these jump sequences; the default high-gain observer reproduces the course too).
  observer: { kind: finite_difference, pole: 100.0 }
  design: ../designs/p1-seed002.design.yaml
