# Mechatronic Systems P-1 as identified in seed 002, with the default rig:
# 5000-count encoders, 10 N·m torque limit, 1 kHz loop (for real-time runs at 1 kHz).
name: p1-1khz
description: Seed 002 P-1 pendubot (theta identified by the seed), seed-002 controller settings, model-based high-gain observer.
ts: 0.001
plant:
  model: { kind: p1 }
  hardware:
    counts_per_rev: 5000
    noise_std: 0.0
    torque_limit: 10.0
controller:
  # Model-based high-gain observer (the default): `pendubot bench observers` measures 0.03x the
  # FD velocity error and no lag; the upright hold of experiment 3 needs 0.15 N·m RMS instead of
  # the FD's 0.63. The seed's FD estimate is plants/p1-seed002.yaml.
  observer: { kind: high_gain }
  catch_weights: { q: [13.0, 5.0, 5.0, 3.0], r: 1.0 }
  energy_removal_gain: 0.2
  throw_mode: tracking
