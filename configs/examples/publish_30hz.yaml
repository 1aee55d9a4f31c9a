extends: ../sim.yaml
loops:
  publish: {rate_hz: 30}
