extends: ../sim.yaml
devices:
  servo_bus:
    baud_rate: 1000000   # the key is `baud`
