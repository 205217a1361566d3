# Mechatronic Systems P-1 as identified in seed 002, with the default rig:
# 5000-count encoders, 10 N·m torque limit, 2 kHz loop.
name: p1
description: Seed 002 P-1 pendubot (theta identified by the seed), seed-002 controller settings.
ts: 0.0005
plant:
  model: { kind: p1 }
  hardware:
    counts_per_rev: 5000
    noise_std: 0.0
    torque_limit: 10.0
controller:
  observer: { kind: finite_difference, pole: 100.0 }
  catch_weights: { q: [13.0, 5.0, 5.0, 3.0], r: 1.0 }
  energy_removal_gain: 0.2
  throw_mode: tracking
