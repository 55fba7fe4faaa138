# A small farm for the tests: two small turbines 200 m apart, two drones, one van.
format_version: "1.0"
name: tiny_farm
robustness_threshold: 0.1
window: {start: "09:00", end: "10:00"}
workspace:
  min_m: [-80.0, -60.0, 0.0]
  max_m: [280.0, 80.0, 60.0]
stations:
  - name: van
    pads_m: [[90.0, 50.0, 1.0], [110.0, 50.0, 1.0]]
    swap_s: 30
    capacity: 1
fleet:
  - name: d1
    station: van
    max_velocity_mps: [6.0, 6.0, 3.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 75.0, reserve_s: 10.0}
  - name: d2
    station: van
    max_velocity_mps: [6.0, 6.0, 3.0]
    max_acceleration_mps2: [3.0, 3.0, 2.0]
    battery: {endurance_s: 75.0, reserve_s: 10.0}
tasks:
  home_half_size_m: 1.0
  home_hold_s: 2.0
  pylon:
    standoff_m: 4.0
    dwell_s: 4.0
    half_size_m: 1.0
    targets:
      - {height_m: 8.0, azimuth_deg: 180}
      - {height_m: 16.0, azimuth_deg: 90}
      - {height_m: 16.0, azimuth_deg: 270}
turbines:
  - name: ta
    structure:
      turbine: {position_m: [0.0, 0.0, 0.0], yaw_deg: -90, hub_height_m: 30.0, blade_length_m: 20.0,
                blade_max_chord_span_m: 4.0, nacelle_size_m: [5.0, 2.0, 2.0], overhang_m: 2.0,
                tower_base_radius_m: 1.0, tower_top_radius_m: 0.7, blade_root_chord_m: 1.0,
                blade_max_chord_m: 1.5, blade_tip_chord_m: 0.5}
  - name: tb
    structure:
      turbine: {position_m: [200.0, 0.0, 0.0], yaw_deg: -90, hub_height_m: 30.0, blade_length_m: 20.0,
                blade_max_chord_span_m: 4.0, nacelle_size_m: [5.0, 2.0, 2.0], overhang_m: 2.0,
                tower_base_radius_m: 1.0, tower_top_radius_m: 0.7, blade_root_chord_m: 1.0,
                blade_max_chord_m: 1.5, blade_tip_chord_m: 0.5}
safety:
  separation_m: 3.0
  obstacle_margin_m: 0.5
solver:
  segment_time_s: 1.0
  sample_period_s: 0.5
