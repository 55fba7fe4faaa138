# Issue 30, mission 4: the NREL 5-MW rotor turned to 40 deg, leading-edge scans; blade 1's path
# passes ~2.9 m from the tower (standoff 8 m, tolerance 1 m, margin 1 m) -> a warning.
format_version: '1.0'
name: nrel5mw_rotor40_leading
horizon_s: 300
robustness_threshold: 0.2
workspace:
  min_m: [-100.0, -100.0, 0.0]
  max_m: [100.0, 100.0, 160.0]
fleet:
- name: uav1
  home_m: [-20.0, -40.0, 2.0]
  max_velocity_mps: [8.0, 8.0, 4.0]
  max_acceleration_mps2: [3.0, 3.0, 2.0]
- name: uav2
  home_m: [0.0, -45.0, 2.0]
  max_velocity_mps: [6.0, 6.0, 3.0]
  max_acceleration_mps2: [2.5, 2.5, 1.5]
- name: uav3
  home_m: [20.0, -40.0, 2.0]
  max_velocity_mps: [5.0, 5.0, 3.0]
  max_acceleration_mps2: [2.0, 2.0, 1.5]
structure:
  turbine:
    position_m: [0.0, 0.0, 0.0]
    yaw_deg: -90.0
    hub_height_m: 90.0
    tower_base_radius_m: 3.0
    tower_top_radius_m: 1.935
    nacelle_size_m: [14.0, 4.0, 4.0]
    overhang_m: 5.0
    hub_radius_m: 1.5
    blade_count: 3
    blade_length_m: 61.5
    blade_root_chord_m: 3.54
    blade_max_chord_m: 4.65
    blade_max_chord_span_m: 12.5
    blade_tip_chord_m: 1.42
    blade_thickness_ratio: 0.3
    rotor_azimuth_deg: 40.0
    rotation: clockwise
tasks:
  home_half_size_m: 1.0
  pylon:
    standoff_m: 8.0
    dwell_s: 10.0
    half_size_m: 1.0
    targets:
    - {height_m: 20.0, azimuth_deg: 180}
    - {height_m: 45.0, azimuth_deg: 90}
    - {height_m: 45.0, azimuth_deg: 270}
    - {height_m: 70.0, azimuth_deg: 180}
  blades:
    standoff_m: 8.0
    tolerance_m: 1.0
    dwell_s: 40.0
    max_scan_speed_mps: 1.5
    span_start_m: 12.5
    span_end_m: 59.0
    scans:
    - {blade: 1, side: leading}
    - {blade: 2, side: leading}
    - {blade: 3, side: leading}
safety: {separation_m: 5.0, obstacle_margin_m: 1.0}
solver: {segment_time_s: 1.0, sample_period_s: 1.0}
