# Unified mode (seed 004, issue 8): the NMPC alone swings the P-1 up from rest and moves it
# between the unforced equilibria, 5 s apart: ↓↓ (rest) → ↓↑ → ↑↑ → ↓↓. No hybrid supervisor;
# `pendubot sim --json` reports each setpoint (reached: |angle errors| < 0.05 rad and
# |velocities| < 0.5 rad/s; held: until the next change).
name: seed004-unforced
description: NMPC alone (seed 004), rest -> down_up -> up_up -> down_down, 5 s apart.
duration: 15.0
ts: 0.0005
initial:
  state: [3.141592653589793, 0.0, 0.0, 0.0]
plant:
  model: { kind: p1 }
  hardware: { counts_per_rev: 5000, noise_std: 0.0, torque_limit: 10.0 }
controller:
  # Not used by the NMPC; named so that no design is computed at start-up.
  design: ../designs/p1.design.yaml
setpoints:
  - { at: 0.0, target: down_up }
  - { at: 5.0, target: up_up }
  - { at: 10.0, target: down_down }
