extends: ../sim.yaml
devices:
  flight_board:
    baud: 921600
    message_intervals: {HIGHRES_IMU: 1000, SCALED_IMU: 0}   # 0: not requested (SCALED_IMU comes from sim.yaml)
