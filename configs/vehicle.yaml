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
  calibration: {}
