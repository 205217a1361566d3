# Unified mode (seed 004, issue 8) as the DDS graph on the wall clock at 2 kHz: the NMPC solves
# every Ts_mpc = 10 ms on the mpc_controller node's worker thread while every loop sample is
# answered at once from the newest plan plus its first-stage feedback (a solve longer than a
# loop sample never holds up a command). The plant reports each setpoint (reached, held), the
# loop latency and missed deadlines at exit. Layout single: every node in one process, no DDS on
# the loop (every topic is still on DDS), the layout that holds 2 kHz on this machine.
name: seed004-unforced-realtime-2khz
description: NMPC alone (seed 004) on its own controller node, real time at 2 kHz.
namespace: /pendubot
localhost_only: true
clock: realtime
rate_hz: 2000
layout: single
scenario: scenarios/seed004-unforced.yaml
nodes:
  plant: { kind: plant }
  observer: { kind: observer }
  supervisor: { kind: supervisor }
  catch_controller: { kind: controller, laws: [kappa_u, kappa_r] }
  mpc_controller: { kind: controller, laws: [nmpc] }
  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }
