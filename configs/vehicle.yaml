# The AET vehicle: geometry, limits, masses and the arm calibration block.
vehicle:
  name: aet
  calibration:
    sections:
    - motors:
      - {sign: 1, offset_mm: 0.0, effective_radius_mm: 24.78587414, coupling: 1.0, deadband_mm: 0.0, lag_s: 0.0}
      - {sign: -1, offset_mm: 0.0, effective_radius_mm: 24.78587414, coupling: 1.0, deadband_mm: 0.0, lag_s: 0.0}
      motor_axes_deg: -90.0
      imu_mount: {tilt_x_deg: 0.0, tilt_y_deg: 0.0, yaw_deg: 0.0}
    - motors:
      - {sign: 1, offset_mm: 0.0, effective_radius_mm: 26.21129208, coupling: 0.875, deadband_mm: 0.0, lag_s: 0.0}
      - {sign: -1, offset_mm: 0.0, effective_radius_mm: 26.21129208, coupling: 0.875, deadband_mm: 0.0, lag_s: 0.0}
      motor_axes_deg: 0.0
      imu_mount: {tilt_x_deg: 0.0, tilt_y_deg: 0.0, yaw_deg: 0.0}
    - motors:
      - {sign: 1, offset_mm: 0.0, effective_radius_mm: 20.71064759, coupling: 0.625, deadband_mm: 0.0, lag_s: 0.0}
      - {sign: -1, offset_mm: 0.0, effective_radius_mm: 20.71064759, coupling: 0.625, deadband_mm: 0.0, lag_s: 0.0}
      motor_axes_deg: 90.0
      imu_mount: {tilt_x_deg: 0.0, tilt_y_deg: 0.0, yaw_deg: 0.0}
    base_yaw_deg: 0.0
    imu_delay_s: 0.0172347093
    fit:
      fitted_from: [1-Figure4a-arm_basis_verification.csv, 2-Figure4b-arm_max_bending_angle.csv, 3-Figure4c-arm_max_move_speed.csv,
        7-Figure5a-arm_single_config_evaluation.csv]
      held_out: [1-Figure4a-arm_basis_verification.csv, 2-Figure4b-arm_max_bending_angle.csv, 3-Figure4c-arm_max_move_speed.csv,
        7-Figure5a-arm_single_config_evaluation.csv]
      model: 'sgains+delay; prior weight 10; held-out scores: leave-one-file-out'
      n_parameters: 4
      held_out_mean_deg: [4.058, 5.302, 9.259]
      held_out_p95_deg: [15.037, 15.198, 33.53]
      ideal_mean_deg: [3.805, 7.304, 10.004]
      authors_mean_deg: [4.145, 6.091, 9.488]
      std: {'sections[0].motors[0].effective_radius_mm': 0.03238, 'sections[1].motors[0].effective_radius_mm': 0.03072,
        'sections[2].motors[0].effective_radius_mm': 0.04166, imu_delay_s: 0.0009117}
