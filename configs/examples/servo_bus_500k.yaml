extends: ../sim.yaml
devices:
  servo_bus:
    baud: 500000
