# The default graph on the wall clock at 1 kHz (Ts = 1 ms, with the design made for it), in the
# `single` layout: every node in one process (container `graph`), samples passed in-process, no
# DDS on the loop (every topic is still published on DDS for tools and peers). `layout: split`
# keeps the plant/driver in its own process (one DDS round trip a sample); `distributed` runs
# each node alone (4 DDS hops a sample: misses deadlines on a loaded 2-core machine).
name: swing-up-realtime-1khz
description: Default graph, real time at 1 kHz, one process.
namespace: /pendubot
localhost_only: true
clock: realtime
rate_hz: 1000
ts: 0.001
layout: single
design: designs/p1-1khz.design.yaml
scenario: scenarios/swing-up-from-rest.yaml
