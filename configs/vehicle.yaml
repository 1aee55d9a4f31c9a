# The AET vehicle: geometry, limits, masses and the arm calibration block.
# Units are in the key names; the code converts to SI once (aet_rt/config/vehicle.py).
vehicle:
  name: aet
  arm:
    # T_V^B = [R_y(pi), (0, 0, -d)]: flight logs give d ~ 0.14 m (confirm from CAD).
    base_offset_mm: 140.0
    # Three equal sections (authors' code 0.21 m, flight logs 0.211 m). Torso 155 g: per section 45 g spread
    # along the arc + 6.7 g end disk with its IMU (3 x 51.7 g).
    sections:
      - {length_mm: 211.0, tendon_radius_mm: 25.0, alpha_max_deg: 105.0, mass_g: 45.0, end_disk_mass_g: 6.7}
      - {length_mm: 211.0, tendon_radius_mm: 25.0, alpha_max_deg: 120.0, mass_g: 45.0, end_disk_mass_g: 6.7}
      - {length_mm: 211.0, tendon_radius_mm: 25.0, alpha_max_deg: 132.0, mass_g: 45.0, end_disk_mass_g: 6.7}
    tool_offset_mm: [0.0, 0.0, 0.0]
    tool_mass_g: 0.0
    payload_mass_g: 0.0
  motors:
    reel_radius_mm: 10.0      # assumed; confirm from CAD
    travel_limit_mm: 60.0     # max-bending log reaches ~58 mm
    speed_limit_mm_s: 10.0    # max-speed log saturates at 10 mm/s
  uav:
    mass_g: 1800.0            # total, including the arm
    inertia_kg_m2: [0.0150, 0.0150, 0.0280]
    arm_length_mm: 159.0      # 318 mm frame
    hover_throttle: 0.5
    torque_per_thrust_m: 0.016       # rotor drag torque / thrust
    thrust_coefficient_n_s2: 3.1e-6  # T = k_f w^2 (~1200 rad/s at hover)
    motor_time_constant_ms: 30.0
    linear_drag_n_s_m: [0.30, 0.30, 0.45]
  # Written by the calibration helper (aet-calibrate); defaults = the ideal eq.-(3) map.
  calibration:
    sections:
    - motors:
      - {sign: 1, offset_mm: 0.0, effective_radius_mm: 23.80952381, coupling: 1.0, deadband_mm: 0.0, lag_s: 0.0}
      - {sign: -1, offset_mm: 0.0, effective_radius_mm: 23.80952381, coupling: 1.0, deadband_mm: 0.0, lag_s: 0.0}
      motor_axes_deg: -90.0
      hysteresis_deg: 0.6480995715
      drag: 0.02872385522
      imu_mount: {tilt_x_deg: 0.0, tilt_y_deg: 0.0, yaw_deg: 0.0}
    - motors:
      - {sign: 1, offset_mm: 0.0, effective_radius_mm: 24.03846154, coupling: 0.875, deadband_mm: 0.0, lag_s: 0.0}
      - {sign: -1, offset_mm: 0.0, effective_radius_mm: 24.03846154, coupling: 0.875, deadband_mm: 0.0, lag_s: 0.0}
      motor_axes_deg: 0.0
      hysteresis_deg: 1.441866376
      drag: 0.13109933
      imu_mount: {tilt_x_deg: 0.0, tilt_y_deg: 0.0, yaw_deg: 0.0}
    - motors:
      - {sign: 1, offset_mm: 0.0, effective_radius_mm: 20.83333333, coupling: 0.625, deadband_mm: 0.0, lag_s: 0.0}
      - {sign: -1, offset_mm: 0.0, effective_radius_mm: 20.83333333, coupling: 0.625, deadband_mm: 0.0, lag_s: 0.0}
      motor_axes_deg: 90.0
      hysteresis_deg: 0.9702691598
      drag: 0.0
      imu_mount: {tilt_x_deg: 0.0, tilt_y_deg: 0.0, yaw_deg: 0.0}
    base_yaw_deg: 0.0
    drag_from: own
    imu_delay_s: 0.009599844105
    fit:
      fitted_from: [1-Figure4a-arm_basis_verification.csv, 2-Figure4b-arm_max_bending_angle.csv, 3-Figure4c-arm_max_move_speed.csv,
        7-Figure5a-arm_single_config_evaluation.csv]
      held_out: [1-Figure4a-arm_basis_verification.csv, 2-Figure4b-arm_max_bending_angle.csv, 3-Figure4c-arm_max_move_speed.csv,
        7-Figure5a-arm_single_config_evaluation.csv]
      model: 'drag+hyst+delay; prior weight 1; held-out scores: leave-one-file-out'
      n_parameters: 6
      held_out_mean_deg: [3.866, 4.354, 4.876]
      held_out_p95_deg: [15.191, 12.458, 12.794]
      ideal_mean_deg: [3.805, 7.304, 9.97]
      authors_mean_deg: [4.145, 6.091, 5.002]
      std: {'sections[0].drag': 0.0009305, 'sections[1].drag': 0.001077, 'sections[0].hysteresis_deg': 0.02619, 'sections[1].hysteresis_deg': 0.03399,
        'sections[2].hysteresis_deg': 0.04711, imu_delay_s: 0.000357}
      fold_std: {'sections[0].drag': 0.01176, 'sections[1].drag': 0.01619, 'sections[0].hysteresis_deg': 0.2748, 'sections[1].hysteresis_deg': 0.1202,
        'sections[2].hysteresis_deg': 0.122, imu_delay_s: 0.008587}
      per_file_mean_deg:
        1-Figure4a-arm_basis_verification.csv: [3.985, 4.208, 4.951]
        2-Figure4b-arm_max_bending_angle.csv: [4.104, 5.758, 6.042]
        3-Figure4c-arm_max_move_speed.csv: [5.018, 4.599, 4.756]
        7-Figure5a-arm_single_config_evaluation.csv: [2.36, 2.851, 3.755]
      per_file_authors_deg:
        1-Figure4a-arm_basis_verification.csv: [4.36, 5.81, 5.406]
        2-Figure4b-arm_max_bending_angle.csv: [4.326, 8.155, 6.049]
        3-Figure4c-arm_max_move_speed.csv: [5.38, 7.161, 4.695]
        7-Figure5a-arm_single_config_evaluation.csv: [2.513, 3.239, 3.856]
