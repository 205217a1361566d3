# The physical-parameter lab arm (launch-configs/plants/lab-arm-physical.yaml) swung up from a
# swinging start with its own design.
name: lab-arm-swing-up
description: Lab arm given by link masses/lengths/inertias, 8 N·m motor, from a swinging start.
duration: 15.0
initial:
  state: [2.2, 3.0, -0.5, -4.0]
  q: 0
  p: 1
plant:
  model:
    kind: physical
    link1: { mass: 0.80, length: 0.25, com: 0.12, inertia: 0.0042, friction: 0.005 }
    link2: { mass: 0.40, length: 0.30, com: 0.15, inertia: 0.0030, friction: 0.002 }
  hardware: { counts_per_rev: 16384, noise_std: 0.0, torque_limit: 8.0 }
controller:
  design: ../designs/lab-arm-physical.design.yaml
