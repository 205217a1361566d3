# A pendubot given only by physical link data (not the P-1): a longer, heavier lab arm.
# theta is derived: theta1 = m1 lc1^2 + m2 l1^2 + I1, theta2 = m2 lc2^2 + I2, theta3 = m2 l1 lc2,
# theta4 = m1 lc1 + m2 l1, theta5 = m2 lc2, theta6/7 = joint friction.
name: lab-arm-physical
description: Aluminium two-link arm, 0.25 m + 0.30 m, 8 N·m motor, 4096-line encoders.
ts: 0.0005
plant:
  model:
    kind: physical

    link1: { mass: 0.80, length: 0.25, com: 0.12, inertia: 0.0042, friction: 0.005 }
    link2: { mass: 0.40, length: 0.30, com: 0.15, inertia: 0.0030, friction: 0.002 }
  hardware:
    counts_per_rev: 16384
    noise_std: 0.0
    torque_limit: 8.0
controller:
  # Model-based high-gain observer (the default; see plants/p1.yaml for why).
  observer: { kind: high_gain }
  catch_weights: { q: [13.0, 5.0, 5.0, 3.0], r: 1.0 }
  energy_removal_gain: 0.2
  throw_mode: tracking
