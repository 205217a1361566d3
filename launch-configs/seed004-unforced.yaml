# Unified mode (seed 004, issue 8) as the DDS graph, lockstep: the NMPC alone on the
# mpc_controller node follows the scenario's setpoints (↓↓ → ↓↑ → ↑↑ → ↓↓, 5 s apart) by sample
# time (the plant reports each setpoint, reached and held, on the true state); the seed-002
# laws keep their owners (unused in this mode).
name: seed004-unforced
description: NMPC alone (seed 004) on its own controller node, lockstep.
namespace: /pendubot
localhost_only: true
clock: lockstep
scenario: scenarios/seed004-unforced.yaml
nodes:
  plant: { kind: plant }
  observer: { kind: observer }
  supervisor: { kind: supervisor }
  catch_controller: { kind: controller, laws: [kappa_u, kappa_r] }
  mpc_controller: { kind: controller, laws: [nmpc] }
  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }
