# The mock-up mission with the structure given as a mesh file (STL, no part names)
# instead of the parametric turbine: the same plan must come out.
format_version: "1.0"
name: mockup_2uav_mesh
horizon_s: 90              # T_N: the mission deadline
robustness_threshold: 0.05 # zeta, metres: the plan must satisfy the spec with this margin

workspace:
  min_m: [-6.0, -6.0, 0.0]
  max_m: [6.0, 6.0, 7.0]

fleet:
  - name: uav1
    home_m: [-2.0, -4.0, 0.5]
    max_velocity_mps: [1.0, 1.0, 0.8]
    max_acceleration_mps2: [1.0, 1.0, 0.8]
  - name: uav2                       # a slower, older airframe
    home_m: [2.0, -4.0, 0.5]
    max_velocity_mps: [0.7, 0.7, 0.5]
    max_acceleration_mps2: [0.6, 0.6, 0.5]

structure:
  # The mock-up turbine as a mesh file without part names (written by
  # `stlmission mesh missions/mockup_2uav.yaml -o missions/meshes/mockup_turbine.stl`):
  # tower and blades are found by geometric segmentation.
  mesh:
    path: meshes/mockup_turbine.stl   # relative to this file
    scale_m_per_unit: 1.0
    position_m: [0.0, 0.0, 0.0]
    yaw_deg: 0.0
    rotation: clockwise               # seen from upwind (symmetric blades: not checkable)

tasks:
  home_half_size_m: 0.25
  pylon:
    standoff_m: 1.0
    dwell_s: 3.0
    half_size_m: 0.25
    targets:
      - {height_m: 1.2, azimuth_deg: 180}
      - {height_m: 2.4, azimuth_deg: 90}
      - {height_m: 2.4, azimuth_deg: 270}
  blades:
    standoff_m: 1.0
    tolerance_m: 0.25
    dwell_s: 4.0
    max_scan_speed_mps: 0.5
    span_start_m: 0.4
    span_end_m: 1.9
    scans:
      - {blade: 1, side: pressure}
      - {blade: 2, side: pressure}
      - {blade: 3, side: pressure}

safety:
  separation_m: 0.8
  obstacle_margin_m: 0.2

solver:
  segment_time_s: 1.0
  sample_period_s: 0.5
