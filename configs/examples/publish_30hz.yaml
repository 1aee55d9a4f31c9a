extends: ../sim.yaml
loops:
  publish: {rate_hz: 30, budget_us: 200, priority: 10}
