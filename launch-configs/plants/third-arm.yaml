# The third published pendubot of issue 13, given by physical data only: links 0.3 / 0.2 m,
# masses 0.559 / 0.604 kg, centres of mass 0.3 / 0.184 m, inertias 0.0535 / 0.0239 kg·m² about
# the *joints*, 6 N·m. This project's plant files take the inertia about the centre of mass
# (core/src/model/params.rs: theta1 = m1 lc1² + m2 l1² + I1 with I1 about the com), so the
# parallel-axis term is removed here: I_com = I_joint − m·lc²
#   link 1: 0.0535 − 0.559·0.3²   = 0.003190 kg·m²
#   link 2: 0.0239 − 0.604·0.184² = 0.003451 kg·m²
# No friction is published; none is assumed. Rig as the P-1's (5000-count encoders, 2 kHz).
name: third-arm
description: Third published pendubot of issue 13 (0.3 m + 0.2 m, 0.559 / 0.604 kg, 6 N·m), physical data, inertias converted to the centre of mass.
ts: 0.0005
plant:
  model:
    kind: physical
    link1: { mass: 0.559, length: 0.3, com: 0.3, inertia: 0.003190, friction: 0.0 }
    link2: { mass: 0.604, length: 0.2, com: 0.184, inertia: 0.003451, friction: 0.0 }
  hardware:
    counts_per_rev: 5000
    noise_std: 0.0
    torque_limit: 6.0
controller:
  # Model-based high-gain observer (the default; see plants/p1.yaml for why).
  observer: { kind: high_gain }
  catch_weights: { q: [13.0, 5.0, 5.0, 3.0], r: 1.0 }
  energy_removal_gain: 0.2
  throw_mode: tracking
