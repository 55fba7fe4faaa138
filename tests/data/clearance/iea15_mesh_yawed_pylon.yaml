# Issue 30, mission 2: the real IEA 15-MW mesh yawed 30 deg, a pylon target under the nacelle
# 9.6 m from it at a 10 m tower standoff, margin 2 m -> a warning, not a refusal.
format_version: '1.0'
name: iea15_mesh_yawed_pylon
horizon_s: 420
robustness_threshold: 0.2
workspace:
  min_m: [-90.0, -140.0, 0.0]
  max_m: [50.0, 140.0, 290.0]
fleet:
- name: uav1
  home_m: [-60.0, -30.0, 2.0]
  max_velocity_mps: [8.0, 8.0, 5.0]
  max_acceleration_mps2: [3.0, 3.0, 2.0]
- name: uav2
  home_m: [-60.0, -10.0, 2.0]
  max_velocity_mps: [8.0, 8.0, 5.0]
  max_acceleration_mps2: [3.0, 3.0, 2.0]
- name: uav3
  home_m: [-60.0, 10.0, 2.0]
  max_velocity_mps: [6.0, 6.0, 4.0]
  max_acceleration_mps2: [2.5, 2.5, 1.5]
- name: uav4
  home_m: [-60.0, 30.0, 2.0]
  max_velocity_mps: [6.0, 6.0, 4.0]
  max_acceleration_mps2: [2.5, 2.5, 1.5]
structure:
  mesh:
    path: ../../../missions/meshes/iea15_turbine.glb
    scale_m_per_unit: 1.0
    position_m: [0.0, 0.0, 0.0]
    yaw_deg: 30.0
    rotation: clockwise
    rotor_azimuth_deg: 60.0
tasks:
  home_half_size_m: 1.0
  pylon:
    standoff_m: 10.0
    dwell_s: 8.0
    half_size_m: 1.0
    targets:
    - {height_m: 135.25, azimuth_deg: 180.0}
    - {height_m: 40.0, azimuth_deg: 180}
  blades:
    standoff_m: 15.0
    tolerance_m: 2.0
    dwell_s: 60.0
    max_scan_speed_mps: 1.5
    span_start_m: 40.0
    span_end_m: 110.0
    scans:
    - {blade: 2, side: leading}
safety: {separation_m: 5.0, obstacle_margin_m: 2.0}
solver: {segment_time_s: 1.0, sample_period_s: 1.0}
