extends: ../sim.yaml
devices:
  servo_bus:
    servos:   # the factory return delay (register 7 = 250 → 500 µs)
      - {id: 1, name: s1_r, section: 1, axis: r, return_delay_us: 500}
      - {id: 2, name: s1_p, section: 1, axis: p, return_delay_us: 500}
      - {id: 3, name: s2_r, section: 2, axis: r, return_delay_us: 500}
      - {id: 4, name: s2_p, section: 2, axis: p, return_delay_us: 500}
      - {id: 5, name: s3_r, section: 3, axis: r, return_delay_us: 500}
      - {id: 6, name: s3_p, section: 3, axis: p, return_delay_us: 500}
