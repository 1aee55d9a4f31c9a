# The built-in simulated vehicle (`make run`): every device is an in-process emulator on a memory: link,
# speaking the real byte protocols, driven by the physics model.
extends: vehicle.yaml

devices:
  arm_sections: 3
  servo_bus:
    link: memory:servo_bus
    baud: 1000000            # nominal: the memory link delays bytes by their wire time at this baud
    servos:
      - {id: 1, name: s1_r, section: 1, axis: r}
      - {id: 2, name: s1_p, section: 1, axis: p}
      - {id: 3, name: s2_r, section: 2, axis: r}
      - {id: 4, name: s2_p, section: 2, axis: p}
      - {id: 5, name: s3_r, section: 3, axis: r}
      - {id: 6, name: s3_p, section: 3, axis: p}
  imus:
    - {disk: 1, link: "memory:imu1", baud: 230400, output_rate_hz: 200}
    - {disk: 2, link: "memory:imu2", baud: 230400, output_rate_hz: 200}
    - {disk: 3, link: "memory:imu3", baud: 230400, output_rate_hz: 200}
  flight_board:
    link: memory:flight_board
    baud: 921600
    message_intervals: {SCALED_IMU: 1000, ATTITUDE_QUATERNION: 100, LOCAL_POSITION_NED: 50, HEARTBEAT: 1, SYS_STATUS: 2}
  odometry:
    link: memory:odometry
    baud: 921600
    rate_hz: 200

logging:
  level: INFO
  status_period_s: 1.0

sim:
  seed: 1
  real_time: true            # `make run` paces the virtual vehicle with the wall clock; tests use false
  physics_hz: 1000           # airframe (motor lag 20 ms, flight board rate loop 500 Hz); the arm at 500 Hz
  faults: {}
