# A field-test mock-up: a 4 m tall turbine in a 12 m x 12 m x 7 m flight arena,
# inspected by two small quadrotors with different limits.
format_version: "1.0"
name: mockup_2uav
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

# The camera (docs/camera.md): a stand-in for the Crazyflie's AI-deck camera (Himax
# HM01B0, 324 x 324 px), fixed level on the airframe (no gimbal); its field of view and
# frame interval are assumptions, not datasheet values.
camera:
  model: Crazyflie AI-deck stand-in (HM01B0 324 x 324, fixed)
  field_of_view_deg: [60.0, 60.0]
  resolution_px: [324, 324]
  focal_length_mm: 1.0
  gimbal_pitch_range_deg: [0.0, 0.0]
  min_trigger_interval_s: 0.1
  max_yaw_rate_degps: 90.0
  max_yaw_acceleration_degps2: 90.0

structure:
  turbine:
    position_m: [0.0, 0.0, 0.0]
    yaw_deg: 90                # rotor faces +y
    hub_height_m: 4.0
    tower_base_radius_m: 0.15
    tower_top_radius_m: 0.1
    nacelle_size_m: [0.6, 0.3, 0.3]
    overhang_m: 0.3
    hub_radius_m: 0.15
    blade_count: 3
    blade_length_m: 2.0
    blade_root_chord_m: 0.2
    blade_max_chord_m: 0.25
    blade_max_chord_span_m: 0.4
    blade_tip_chord_m: 0.08
    blade_thickness_ratio: 0.3
    rotor_azimuth_deg: 0       # blade 1 points down along the tower
    rotation: clockwise        # seen from upwind, as utility turbines turn: decides the leading edge

tasks:
  home_half_size_m: 0.25
  pylon:
    standoff_m: 1.0
    dwell_s: 3.0
    half_size_m: 0.25
    imaging:                 # what every photo must achieve (docs/camera.md)
      max_gsd_mm: 8.0
      forward_overlap: 0.7
      max_incidence_deg: 60.0
      pointing_tolerance_m: 0.15
      patch_radius_m: 0.1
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
    imaging:                 # what every photo must achieve (docs/camera.md)
      max_gsd_mm: 8.0
      forward_overlap: 0.7
      max_incidence_deg: 60.0
      pointing_tolerance_m: 0.15
      patch_radius_m: 0.1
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

# How the plan is certified in flight (docs/flight.md): `stlmission run` flies it 59 seeded
# times on rotorpy's Crazyflie with the `dob` controller in Dryden 2 m/s wind with 0.5 m/s
# gusts, blowing towards +x and +y in turn, and re-plans with the measured losses until
# every flight keeps ζ (59 without a failure: a 95 %/95 % statement). `run --no-fly` skips it.
flight:
  vehicle: crazyflie
  controller: dob
  wind: {mean_mps: 2.0, gust_mps: 0.5, headings_deg: [0, 90]}
  flights: 59
  confidence: 0.95
  max_rounds: 3
