# The main job: the P-1 hanging at rest, swung up and held at the upright.
name: swing-up-from-rest
description: From rest (A_r, with a small offset so the encoders see motion), recovery -> catch at rest -> throw up -> catch at the upright, held.
duration: 12.0
ts: 0.0005
initial:
  state: [3.0, 0.0, 0.1, 0.0]
  q: 0
  p: 1
plant:
  model: { kind: p1 }
  hardware: { counts_per_rev: 5000, noise_std: 0.0, torque_limit: 10.0 }
controller:
  design: ../designs/p1.design.yaml
