# Seed 002 experiment 1: recovery -> catch at A_r -> throw -> catch at A_u.
name: seed002-exp1
description: Seed 002 experiment 1 from x0 = [-0.96, -9.68, 1.12, 12.5], q0 = 0, p0 = 1.
duration: 15.0
initial:
  state: [-0.96, -9.68, 1.12, 12.5]
  q: 0
  p: 1
controller:
  design: ../designs/p1.design.yaml
