# Full-scale inspection of an NREL 5-MW reference turbine (hub height 90 m, rotor
# diameter 126 m) by three inspection drones with different limits. The rotor is
# parked in a "Y" with blade 1 pointing down along the tower.
format_version: "1.0"
name: nrel5mw_3uav
horizon_s: 300             # T_N, seconds
robustness_threshold: 0.2  # zeta, metres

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

# The camera (docs/camera.md): a 45 MP full-frame inspection camera of the DJI Zenmuse
# P1 class (35.9 x 24 mm sensor, 8192 x 5460 px, 0.7 s fastest interval) with a 35 mm
# lens, on a gimbal that pitches from straight down to straight up (upper blades' edges
# face down: they are seen from below). Yaw limits are a cautious inspection setting.
camera:
  model: full-frame 45 MP, 35 mm lens
  sensor_size_mm: [35.9, 24.0]
  resolution_px: [8192, 5460]
  focal_length_mm: 35.0
  gimbal_pitch_range_deg: [-90.0, 90.0]
  min_trigger_interval_s: 0.7
  max_yaw_rate_degps: 30.0
  max_yaw_acceleration_degps2: 30.0

structure:
  turbine:                   # NREL 5-MW defaults; the nacelle box is our choice
    position_m: [0.0, 0.0, 0.0]
    yaw_deg: -90             # rotor faces -y, towards the drones' homes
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
    rotor_azimuth_deg: 0
    rotation: clockwise      # seen from upwind, as the NREL 5-MW turns: decides the leading edge

tasks:
  home_half_size_m: 1.0
  pylon:
    standoff_m: 8.0
    dwell_s: 10.0
    half_size_m: 1.0
    imaging:                 # what every photo must achieve (docs/camera.md)
      max_gsd_mm: 2.0
      forward_overlap: 0.7
      max_incidence_deg: 60.0
      pointing_tolerance_m: 0.5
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
    imaging:                 # what every photo must achieve (docs/camera.md)
      max_gsd_mm: 2.5
      forward_overlap: 0.7
      max_incidence_deg: 60.0
      pointing_tolerance_m: 0.5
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

safety:
  separation_m: 5.0
  obstacle_margin_m: 1.0

solver:
  segment_time_s: 1.0
  sample_period_s: 1.0

# How the plan is certified in flight (docs/flight.md): `stlmission run` flies it 59 seeded
# times on the `inspection` quadrotor with the `dob` controller in Dryden 5 m/s wind with
# 1 m/s gusts, blowing towards +x and +y in turn, and re-plans with the measured losses
# until every flight keeps ζ (59 without a failure: a 95 %/95 % statement). Measured: the
# plan keeps ζ in 59/59 flights (lowest 0.272). It is not certified for 8 m/s: there a
# ~4σ gust pins the tilt at its limit (docs/flight.md). `run --no-fly` skips the flights.
flight:
  vehicle: inspection
  controller: dob
  wind: {mean_mps: 5.0, gust_mps: 1.0, headings_deg: [0, 90]}
  flights: 59
  confidence: 0.95
  max_rounds: 3
