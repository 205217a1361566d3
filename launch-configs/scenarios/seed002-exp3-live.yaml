# Seed 002 experiment 3 driven live: the start of seed002-exp3.yaml without its scheduled pushes;
# they are injected from the command line (`pendubot inject --at 11 torque --joint 1 --torque 1.0`
# ... as in seed002-exp3.yaml; tests/operator.rs does exactly that).
name: seed002-exp3-live
description: Seed 002 experiment 3 without scheduled pushes (they come from `pendubot inject`, see docs/tools.md).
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
