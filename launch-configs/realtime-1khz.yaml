# The default graph on the wall clock at 1 kHz (Ts = 1 ms, with the design made for it).
name: swing-up-realtime-1khz
description: Default graph, real time at 1 kHz.
namespace: /pendubot
localhost_only: true
clock: realtime
rate_hz: 1000
ts: 0.001
design: designs/p1-1khz.design.yaml
scenario: scenarios/swing-up-from-rest.yaml
