# The hybrid supervisor with the NMPC catch at the upright (issue 8): the swing-up from rest of
# swing-up-from-rest.yaml, q = -3 served by the NMPC (law "nmpc") instead of the saturated LQR
# kappa_u. Its basin (the design's estimate, 10 N·m, quantized encoders, same observer):
# every sample caught up to W_u = 0.55, against kappa_u's 10 % there, so the thresholds are the
# ones `pendubot design` proposes from that basin: c_u = min(c_basin / 2, 0.08) = 0.08 and
# c_u_exit = c_even_odds = 0.55 (seed 002's values); the rest is p1.design.yaml's.
name: nmpc-catch
description: From rest, recovery -> catch at rest -> throw up -> NMPC catch at the upright, held.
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
  catch_law: nmpc
  supervisor:
    thresholds:
      c_u: 0.08
      c_u_exit: 0.55
      c_r: 0.2
      c_r_exit: 2.0
      c_r_to_u: 0.01
      c_ur_to_r: 0.1
      c_ru_to_r: 0.1
    timers:
      t_r_to_u: 3.0655
      t_ur_to_r: 2.0
      t_ru_to_r: 3.2845
      t_reset: 8.0
      t_calib: 7.0
