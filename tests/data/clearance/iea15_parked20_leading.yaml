# Issue 30, mission 1: a parametric IEA 15-MW-like rotor parked at 20 deg, a 12 m leading-edge
# scan of blade 1 whose path passes ~8.3 m from the tower (nearer than the standoff), with a
# 2 m obstacle margin: the standoff is to the blade, the tower keeps the margin -> a warning.
format_version: '1.0'
name: iea15_parked20_leading
horizon_s: 400
robustness_threshold: 0.2
workspace:
  min_m: [-140.0, -140.0, 0.0]
  max_m: [140.0, 140.0, 290.0]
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
    yaw_deg: -90
    hub_height_m: 150.0
    tower_base_radius_m: 5.0
    tower_top_radius_m: 3.25
    nacelle_size_m: [20.0, 8.0, 8.0]
    overhang_m: 12.0
    hub_radius_m: 3.0
    blade_count: 3
    blade_length_m: 117.0
    blade_root_chord_m: 5.2
    blade_max_chord_m: 5.77
    blade_max_chord_span_m: 27.0
    blade_tip_chord_m: 0.5
    blade_thickness_ratio: 0.3
    rotor_azimuth_deg: 20.0
    rotation: clockwise
tasks:
  home_half_size_m: 1.0
  pylon:
    standoff_m: 8.0
    dwell_s: 10.0
    half_size_m: 1.0
    targets:
    - {height_m: 60.0, azimuth_deg: 180}
  blades:
    standoff_m: 12.0
    tolerance_m: 1.5
    dwell_s: 70.0
    max_scan_speed_mps: 1.5
    span_start_m: 30.0
    span_end_m: 110.0
    scans:
    - {blade: 1, side: leading}
safety: {separation_m: 5.0, obstacle_margin_m: 2.0}
solver: {segment_time_s: 1.0, sample_period_s: 1.0}
