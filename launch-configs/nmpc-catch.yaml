# The hybrid supervisor with the NMPC catch (issue 8) as the DDS graph, lockstep: the default
# graph plus an mpc_controller node that computes law nmpc (q = -3); kappa_u stays on the
# catch controller (unused by this scenario, but every seed-002 law needs an owner).
name: nmpc-catch
description: Swing-up from rest, NMPC catch at the upright on its own controller node, lockstep.
namespace: /pendubot
localhost_only: true
clock: lockstep
scenario: scenarios/nmpc-catch.yaml
nodes:
  plant: { kind: plant }
  observer: { kind: observer }
  supervisor: { kind: supervisor }
  catch_controller: { kind: controller, laws: [kappa_u, kappa_r] }
  mpc_controller: { kind: controller, laws: [nmpc] }
  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }
