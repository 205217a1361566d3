# The hybrid supervisor with the NMPC catch at the upright (issue 8): the swing-up from rest of
# swing-up-from-rest.yaml, q = -3 served by the NMPC (law "nmpc") instead of the saturated LQR
# kappa_u. The design is the one `pendubot design` makes for this catch:
#   pendubot design launch-configs/plants/p1.yaml --catch-law nmpc -o launch-configs/designs/p1-nmpc.design.yaml
# It estimates the basin of the NMPC catch with the estimator it uses for kappa_u (10 N·m,
# quantized encoders, same observer): every sample caught up to W_u = 0.55, against kappa_u's
# 10 % there, and proposes from it c_u = min(c_basin / 2, 0.08) = 0.08 and
# c_u_exit = c_even_odds = 0.55; throws and timers are checked in closed loop with this catch.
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
  design: ../designs/p1-nmpc.design.yaml
  catch_law: nmpc
