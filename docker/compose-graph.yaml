# The main job for docker/compose.yaml: launch-configs/default.yaml with `localhost_only: false`,
# because each node runs in its own container and DDS has to discover and talk across the
# bridge network. Mounted read-only at /opt/pendubot/launch-configs/compose-graph.yaml, beside
# default.yaml, so `scenario:` resolves inside the image. No `domain_id`: ROS_DOMAIN_ID
# (compose sets it, default 0) decides.
name: swing-up
description: Default graph (plant, observer, supervisor, catch and swing controllers), lockstep, one container per node.
namespace: /pendubot
localhost_only: false
clock: lockstep
scenario: scenarios/swing-up-from-rest.yaml
