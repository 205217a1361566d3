# Unified mode (seed 004, issue 8): the NMPC alone, rest to rest through the four forced
# equilibria (link 2 up, link 1 at ±π/4 from the vertical, held by a constant torque), 5 s
# apart: forced_down_plus (φ1 = 3π/4) → forced_up_plus (π/4) → forced_up_minus (−π/4) →
# forced_down_minus (−3π/4) → down_down (rest).
name: seed004-forced
description: NMPC alone (seed 004), rest through the four forced equilibria at ±π/4 back to rest, 5 s apart.
duration: 25.0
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
  - { at: 0.0, target: forced_down_plus }
  - { at: 5.0, target: forced_up_plus }
  - { at: 10.0, target: forced_up_minus }
  - { at: 15.0, target: forced_down_minus }
  - { at: 20.0, target: down_down }
