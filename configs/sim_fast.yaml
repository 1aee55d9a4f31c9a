# The built-in simulated vehicle at half its sensor, airframe-physics and tendon-speed-loop rates: for batch runs
# (sweeps, long missions) where turnaround matters more than fidelity. NOT the vehicle's rates: fly sim.yaml to
# test the runtime as it runs on the vehicle (the 5x goal of tools/bench/sim.py is measured there).
# Its cost and fidelity against sim.yaml: tools/bench/README.md.
extends: sim.yaml

devices:
  imus:  # a list: replaced whole, so every IMU is repeated here
    - {disk: 1, link: "memory:imu1", baud: 230400, output_rate_hz: 100}
    - {disk: 2, link: "memory:imu2", baud: 230400, output_rate_hz: 100}
    - {disk: 3, link: "memory:imu3", baud: 230400, output_rate_hz: 100}
  flight_board:
    message_intervals: {SCALED_IMU: 500}  # the 1 kHz EKF predicts on each sample twice
  odometry:
    rate_hz: 100

loops:
  speed: {rate_hz: 250, budget_us: 300, priority: 1}  # and with it the servo bus cycle

sim:
  physics_hz: 500  # the airframe; the arm stays at 500 Hz
