# The pendubot of the RealAIGym double-pendulum benchmark ("robustness v2" leaderboard):
# double_pendulum design C.1, model 1.0 (data/system_identification/identified_parameters/
# design_C.1/model_1.0), with the leaderboard's settings: no friction, motor inertia 0, a 6 N·m
# motor on the shoulder, the elbow passive, Ts = 2 ms (500 Hz).
# Link inertias there are about the joints (I1 = 0.031887, I2 = 0.050870 kg·m²); here they are
# given about the centres of mass (inertia = I − m r²), so theta is the same.
# The benchmark measures exact positions (no encoder quantization): counts_per_rev 0.
name: realaigym-pendubot
description: RealAIGym double_pendulum pendubot (design C.1, model 1.0), 6 N·m shoulder motor, 500 Hz.
ts: 0.002
plant:
  model:
    kind: physical
    link1: { mass: 0.5234602302310271, length: 0.2, com: 0.2, inertia: 0.01094879038227203, friction: 0.0 }
    link2: { mass: 0.6255677234174437, length: 0.3, com: 0.25569305436052964, inertia: 0.009970894693799519, friction: 0.0 }
  hardware:
    counts_per_rev: 0
    noise_std: 0.0
    torque_limit: 6.0
controller:
  observer: { kind: high_gain }
  # Robustified for the benchmark (`pendubot bench robustness`, docs/reliability.md): a softer
  # upright catch (r = 30: smaller gains tolerate more delay and velocity noise), softer
  # tracking of the throws (they meet a wrong model), and a wider catch region than the design's
  # proposal (c_u 0.015 / c_u_exit 0.1), which the saturated LQR holds in these trials.
  # The catch at rest is entered early (c_r 3.0) and the throw up starts before the arm is fully
  # at rest (c_r_to_u 0.3): a retry after a lost catch fits in the 10 s more often (H6).
  catch_weights: { q: [13.0, 5.0, 5.0, 3.0], r: 30.0 }
  energy_removal_gain: 0.2
  throw_mode: tracking
  # The estimate is predicted 20 ms forward with the nominal model and the applied torques (H6):
  # the benchmark's delays are 0…40 ms, so the prediction is off by at most 20 ms either way,
  # inside what the catch and the throws tolerate (without it the catch fails beyond 28 ms).
  delay_compensation: 0.02
  tracking_weights: { q: [100.0, 1.0, 100.0, 1.0], r: 1.0 }
  supervisor:
    thresholds: { c_u: 0.04, c_u_exit: 0.5, c_r: 3.0, c_r_exit: 6.0, c_r_to_u: 0.3, c_ur_to_r: 0.1, c_ru_to_r: 0.1 }
    timers: { t_r_to_u: 1.97, t_ur_to_r: 2.0, t_ru_to_r: 2.0, t_reset: 8.0, t_calib: 7.0 }
  design: ../designs/realaigym-pendubot.design.yaml
  # --- R1 (issue 10, perturbations): re-swing from any state. A pulse that knocks the arm out
  # of the upright catch (or a throw up that misses) no longer goes to recovery → rest catch →
  # throw (5–8 s here): q = 3 swings it straight back with the NMPC (seed 004's swing/balance
  # weights, 1 s horizon, no φ1 bounds), rule 4 hands over to κ_u below W_u = 0.4 J, and the
  # re-swing gives up after 8 s (rule 15). docs/reliability.md has the figures.
  # R3 (issue 10, model criterion): the re-swing NMPC damps both velocities, weight 10 on φ̇1
  # and φ̇2 instead of seed 004's 1 (swing and balance sets; everything else as the default
  # re-swing NMPC: no φ1 bounds, no push). With a wrong link 2 the default weights leave the arm
  # in a limit cycle (link 1 held up with link 2 whirling, or the whole arm turning at
  # 5–10 rad/s) that the 1 s horizon never breaks; the damping breaks it (`bench robustness`,
  # measured feed: model 74.8 % → 81.9 %, overall 0.947 → 0.970; docs/reliability.md).
  # A1 (issue 10, model criterion): the re-swing plans with a model identified online from the
  # arm's motion (θ1…θ5 from the power balance over 0.1 s windows, a robust fit over the last
  # 4 s with the nominal model as prior; pendubot_core::model::identify). A light link 2 or a
  # heavy I2 no longer leaves the re-swing in a limit cycle: model 81.9 % → 88.1 % (measured
  # feed), perturbations unchanged at 100 %; docs/reliability.md.
  reswing:
    adapt_model: {}
    timeout: 8.0
    catch_threshold: 0.4
    nmpc:
      phi1_bounds: null
      initial_push: 0.0
      swing: { q: [200.0, 200.0, 10.0, 200.0, 200.0, 10.0, 1.5], r: 0.75 }
      balance: { q: [2000.0, 2000.0, 10.0, 100.0, 100.0, 10.0, 800.0], r: 0.75 }
