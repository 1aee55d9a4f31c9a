# The built-in simulated vehicle with the attitude EKF on filterpy (estimation.attitude.implementation) instead of
# the hand-written numpy filter: the same model, to cross-check the fast filter in the whole loop. A filterpy run
# costs too much for a 1 ms tick, so its ekf task runs at 250 Hz on the odd ticks the 500 Hz speed loop leaves free.
extends: sim.yaml

estimation:
  attitude:
    implementation: filterpy

loops:
  ekf: {rate_hz: 250, budget_us: 600, priority: 0, phase: 1}
