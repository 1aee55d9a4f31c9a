extends: ../sim.yaml
devices:
  imus:
    - {disk: 1, link: "memory:imu1", baud: 9600, output_rate_hz: 200}
    - {disk: 2, link: "memory:imu2", baud: 230400, output_rate_hz: 200}
    - {disk: 3, link: "memory:imu3", baud: 230400, output_rate_hz: 200}
