# The default graph on the wall clock at the seed's 2 kHz, in the `single` layout (the one that
# meets 0 missed deadlines and loop p99 <= 50 us on this 2-core machine): every node in one
# process (container `graph`), samples passed in-process, every topic still published on DDS.
# Zero-order hold of the newest command; loop latency, missed deadlines and the latency
# histogram reported by the plant at exit and on /diagnostics. `layout: split` (plant/driver
# process + control container, one DDS round trip a sample) needs an idle machine or
# `realtime_priority` at 2 kHz.
name: swing-up-realtime-2khz
description: Default graph, real time at 2 kHz, one process.
namespace: /pendubot
localhost_only: true
clock: realtime
rate_hz: 2000
layout: single
scenario: scenarios/swing-up-from-rest.yaml
