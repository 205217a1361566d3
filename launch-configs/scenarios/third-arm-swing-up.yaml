# Issue 13's third published pendubot (launch-configs/plants/third-arm.yaml, 6 N·m) hanging at
# rest, swung up with its own design (the PFL search alone finds no throw up that lands).
name: third-arm-swing-up
description: Third published arm (0.3 m + 0.2 m, 6 N·m) from rest, recovery -> catch at rest -> throw up -> catch at the upright, held.
duration: 12.0
ts: 0.0005
initial:
  state: [3.0, 0.0, 0.1, 0.0]
  q: 0
  p: 1
plant:
  model:
    kind: physical
    link1: { mass: 0.559, length: 0.3, com: 0.3, inertia: 0.003190, friction: 0.0 }
    link2: { mass: 0.604, length: 0.2, com: 0.184, inertia: 0.003451, friction: 0.0 }
  hardware: { counts_per_rev: 5000, noise_std: 0.0, torque_limit: 6.0 }
controller:
  design: ../designs/third-arm.design.yaml
