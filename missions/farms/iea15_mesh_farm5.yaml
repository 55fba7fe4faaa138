# Five real IEA Wind 15-MW reference turbines (../meshes/iea15_turbine.glb, as in
# iea15_mesh_4uav.yaml, rotor parked in an inverted "Y") on a 2 x 3 grid with 500 m x
# 600 m spacing (one place empty), inspected by four inspection-class drones with
# 25-minute batteries (2 minutes kept in reserve) from one van whose crew swaps a
# battery in 3 minutes; every turbine gets iea15_mesh_4uav.yaml's tasks (3 tower
# targets, all 12 blade sides).
format_version: "1.0"
name: iea15_mesh_farm5
robustness_threshold: 0.2  # zeta, metres
window: {start: "08:00", end: "18:00"}

workspace:
  min_m: [-200.0, -200.0, 0.0]
  max_m: [1200.0, 800.0, 290.0]

stations:
  - name: van
    pads_m: [[490.0, 290.0, 2.0], [515.0, 290.0, 2.0], [490.0, 315.0, 2.0], [515.0, 315.0, 2.0]]
    swap_s: 180
    capacity: 1

fleet:
  - name: uav1
    station: van
    max_velocity_mps: [8.0, 8.0, 5.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}
  - name: uav2
    station: van
    max_velocity_mps: [8.0, 8.0, 5.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}
  - name: uav3
    station: van
    max_velocity_mps: [8.0, 8.0, 5.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}
  - name: uav4
    station: van
    max_velocity_mps: [8.0, 8.0, 5.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}

tasks:                     # the template every turbine uses
  home_half_size_m: 1.0
  pylon:
    standoff_m: 10.0
    dwell_s: 8.0
    half_size_m: 1.0
    targets:
      - {height_m: 40.0, azimuth_deg: 180}
      - {height_m: 90.0, azimuth_deg: 90}
      - {height_m: 90.0, azimuth_deg: 270}
  blades:
    standoff_m: 15.0
    tolerance_m: 2.0
    dwell_s: 60.0
    max_scan_speed_mps: 1.5
    span_start_m: 40.0
    span_end_m: 110.0
    scans:
      - {blade: 1, side: pressure}
      - {blade: 1, side: leading}
      - {blade: 1, side: trailing}
      - {blade: 1, side: suction}
      - {blade: 2, side: pressure}
      - {blade: 2, side: leading}
      - {blade: 2, side: trailing}
      - {blade: 2, side: suction}
      - {blade: 3, side: pressure}
      - {blade: 3, side: leading}
      - {blade: 3, side: trailing}
      - {blade: 3, side: suction}

turbines:                  # rotors face -x
  - name: t00
    structure:
      mesh: {path: ../meshes/iea15_turbine.glb, position_m: [0.0, 0.0, 0.0], rotation: clockwise,
             rotor_azimuth_deg: 60.0}
  - name: t01
    structure:
      mesh: {path: ../meshes/iea15_turbine.glb, position_m: [500.0, 0.0, 0.0], rotation: clockwise,
             rotor_azimuth_deg: 60.0}
  - name: t02
    structure:
      mesh: {path: ../meshes/iea15_turbine.glb, position_m: [1000.0, 0.0, 0.0], rotation: clockwise,
             rotor_azimuth_deg: 60.0}
  - name: t10
    structure:
      mesh: {path: ../meshes/iea15_turbine.glb, position_m: [0.0, 600.0, 0.0], rotation: clockwise,
             rotor_azimuth_deg: 60.0}
  - name: t12
    structure:
      mesh: {path: ../meshes/iea15_turbine.glb, position_m: [1000.0, 600.0, 0.0], rotation: clockwise,
             rotor_azimuth_deg: 60.0}

safety:
  separation_m: 5.0
  obstacle_margin_m: 1.0

solver:
  segment_time_s: 1.0
  sample_period_s: 1.0
