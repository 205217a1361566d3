# Unified mode (seed 004, issue 8) as the DDS graph, lockstep: the NMPC alone on the
# mpc_controller node goes rest to rest through the four forced equilibria (link 2 up, link 1
# at ±π/4 from the vertical, held by a constant torque), 5 s apart, following the scenario's
# setpoints by sample time; the plant reports each setpoint (reached, held) on the true state.
# The seed-002 laws keep their owners (unused in this mode).
name: seed004-forced
description: NMPC alone (seed 004) through the forced equilibria on its own controller node, lockstep.
namespace: /pendubot
localhost_only: true
clock: lockstep
scenario: scenarios/seed004-forced.yaml
nodes:
  plant: { kind: plant }
  observer: { kind: observer }
  supervisor: { kind: supervisor }
  catch_controller: { kind: controller, laws: [kappa_u, kappa_r] }
  mpc_controller: { kind: controller, laws: [nmpc] }
  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }
