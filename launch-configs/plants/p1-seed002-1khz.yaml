# Mechatronic Systems P-1 exactly as seed 002 ran it (its FD velocity estimate): the design the
# seed-faithful experiment scenarios (seed002-exp*) use. Default rig:
# 5000-count encoders, 10 N·m torque limit, 1 kHz loop (the seed-002 experiments in real time).
name: p1-seed002-1khz
description: Seed 002 P-1 pendubot (theta identified by the seed), seed-002 controller settings including its finite-difference velocity estimate.
ts: 0.001
plant:
  model: { kind: p1 }
  hardware:
    counts_per_rev: 5000
    noise_std: 0.0
    torque_limit: 10.0
controller:
  # Seed 002's velocity estimate: first-order filtered finite difference, pole 100 rad/s.
  observer: { kind: finite_difference, pole: 100.0 }
  catch_weights: { q: [13.0, 5.0, 5.0, 3.0], r: 1.0 }
  energy_removal_gain: 0.2
  throw_mode: tracking
