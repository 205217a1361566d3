# The default graph (plant, observer, supervisor, catch_controller, swing_controller), one
# container per node, all from the one image, on a user-defined bridge network where DDS
# discovers over multicast. Every node reads the same launch config, docker/compose-graph.yaml
# (the default graph with localhost_only: false), mounted into the image's launch-configs/.
#
# From the repository root; the plant ends the run and its exit code is the run's:
#
#     docker compose -f docker/compose.yaml up --build --abort-on-container-exit --exit-code-from plant
#
# ROS_DOMAIN_ID (default 0) is taken from the shell or an .env file: ROS_DOMAIN_ID=7 docker compose ...
name: pendubot

x-node: &node
  image: pendubot:latest
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
  volumes:
    - type: bind
      source: ./compose-graph.yaml
      target: /opt/pendubot/launch-configs/compose-graph.yaml
      read_only: true
  networks:
    - dds

services:
  # Only the plant builds the image: several services building one tag in parallel collide
  # ("image ... already exists"); the others use the image it builds and never pull it.
  plant:
    <<: *node
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["node", "plant", "--config", "launch-configs/compose-graph.yaml"]
    # Started last, so its startup wait covers only discovery.
    depends_on:
      - observer
      - supervisor
      - catch_controller
      - swing_controller

  observer:
    <<: *node
    pull_policy: never
    command: ["node", "observer", "--config", "launch-configs/compose-graph.yaml"]

  supervisor:
    <<: *node
    pull_policy: never
    command: ["node", "supervisor", "--config", "launch-configs/compose-graph.yaml"]

  catch_controller:
    <<: *node
    pull_policy: never
    command: ["node", "catch_controller", "--config", "launch-configs/compose-graph.yaml"]

  swing_controller:
    <<: *node
    pull_policy: never
    command: ["node", "swing_controller", "--config", "launch-configs/compose-graph.yaml"]

networks:
  dds:
    driver: bridge
