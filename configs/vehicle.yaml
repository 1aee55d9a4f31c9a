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
