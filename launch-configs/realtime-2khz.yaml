# The default graph on the wall clock at the seed's 2 kHz: zero-order hold of the newest
# command, loop latency and missed deadlines reported by the plant at exit and on /diagnostics.
name: swing-up-realtime-2khz
description: Default graph, real time at 2 kHz.
namespace: /pendubot
localhost_only: true
clock: realtime
rate_hz: 2000
scenario: scenarios/swing-up-from-rest.yaml
