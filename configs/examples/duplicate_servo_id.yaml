extends: ../sim.yaml
devices:
  servo_bus:
    servos:
      - {id: 1, name: s1_r, section: 1, axis: r}
      - {id: 2, name: s1_p, section: 1, axis: p}
      - {id: 3, name: s2_r, section: 2, axis: r}
      - {id: 3, name: s2_p, section: 2, axis: p}
      - {id: 5, name: s3_r, section: 3, axis: r}
      - {id: 6, name: s3_p, section: 3, axis: p}
