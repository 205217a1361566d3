# The default graph under DDS Security (docs/security.md): every process joins with its own
# enclave of the keystore; without valid credentials a node refuses to start. Make the keystore
# first:
#   pendubot security generate-artifacts keystore --config launch-configs/secure.yaml
name: swing-up-secure
description: Default graph (lockstep) with DDS Security enforced (SROS2 keystore ../keystore).
namespace: /pendubot
localhost_only: true
clock: lockstep
scenario: scenarios/swing-up-from-rest.yaml
security:
  keystore: ../keystore
  enforce: true
