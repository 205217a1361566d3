# Mechatronic Systems P-1 as identified in seed 002, with the default rig:
# 5000-count encoders, 10 N·m torque limit, 1 kHz loop (for real-time runs at 1 kHz).
name: p1-1khz
description: Seed 002 P-1 pendubot (theta identified by the seed), seed-002 controller settings.
ts: 0.001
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
