# The main job: the whole graph in lockstep sim time — the simulated P-1 hanging at rest is
# swung up and caught at the upright; the supervisor prints its mode changes as they happen.
name: swing-up
description: Default graph (plant, observer, supervisor, catch and swing controllers), lockstep.
namespace: /pendubot
localhost_only: true
clock: lockstep
scenario: scenarios/swing-up-from-rest.yaml
