# A day at a wind farm: ten NREL 5-MW turbines on a 3 x 4 grid with 500 m spacing (two
# grid places are empty), inspected by four inspection-class drones with 25-minute
# batteries (2 minutes kept in reserve) from one van whose crew swaps a battery in
# 3 minutes. Every turbine gets the tasks of nrel5mw_3uav.yaml (4 tower targets, 9
# blade sides). The van parks on the service road between the middle turbines.
format_version: "1.0"
name: nrel5mw_farm10
robustness_threshold: 0.2  # zeta, metres
window: {start: "08:00", end: "18:00"}

workspace:                 # the farm's airspace
  min_m: [-150.0, -150.0, 0.0]
  max_m: [1650.0, 1150.0, 200.0]

stations:
  - name: van
    pads_m: [[740.0, 510.0, 2.0], [765.0, 510.0, 2.0], [740.0, 535.0, 2.0], [765.0, 535.0, 2.0]]
    swap_s: 180            # one battery swap
    capacity: 1            # one crew: one swap at a time

fleet:
  - name: uav1
    station: van
    max_velocity_mps: [8.0, 8.0, 4.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}
  - name: uav2
    station: van
    max_velocity_mps: [8.0, 8.0, 4.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}
  - name: uav3
    station: van
    max_velocity_mps: [8.0, 8.0, 4.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}
  - name: uav4
    station: van
    max_velocity_mps: [8.0, 8.0, 4.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 1500.0, reserve_s: 120.0}

tasks:                     # the template every turbine uses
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
      - {blade: 1, side: pressure}
      - {blade: 1, side: leading}
      - {blade: 1, side: trailing}
      - {blade: 2, side: pressure}
      - {blade: 2, side: leading}
      - {blade: 2, side: trailing}
      - {blade: 3, side: pressure}
      - {blade: 3, side: leading}
      - {blade: 3, side: trailing}

turbines:                  # NREL 5-MW defaults; rotors face -y (the wind), parked in a "Y"

  - {name: t00, structure: {turbine: {position_m: [0.0, 0.0, 0.0], yaw_deg: -90}}}
  - {name: t01, structure: {turbine: {position_m: [500.0, 0.0, 0.0], yaw_deg: -90}}}
  - {name: t02, structure: {turbine: {position_m: [1000.0, 0.0, 0.0], yaw_deg: -90}}}
  - {name: t10, structure: {turbine: {position_m: [0.0, 500.0, 0.0], yaw_deg: -90}}}
  - {name: t11, structure: {turbine: {position_m: [500.0, 500.0, 0.0], yaw_deg: -90}}}
  - {name: t12, structure: {turbine: {position_m: [1000.0, 500.0, 0.0], yaw_deg: -90}}}
  - {name: t13, structure: {turbine: {position_m: [1500.0, 500.0, 0.0], yaw_deg: -90}}}
  - {name: t21, structure: {turbine: {position_m: [500.0, 1000.0, 0.0], yaw_deg: -90}}}
  - {name: t22, structure: {turbine: {position_m: [1000.0, 1000.0, 0.0], yaw_deg: -90}}}
  - {name: t23, structure: {turbine: {position_m: [1500.0, 1000.0, 0.0], yaw_deg: -90}}}

safety:
  separation_m: 5.0
  obstacle_margin_m: 1.0

solver:
  segment_time_s: 1.0
  sample_period_s: 1.0
