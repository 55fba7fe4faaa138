# The real IEA Wind 15-MW reference turbine (meshes/iea15_turbine.glb: the published
# tower and the lofted CAD blade, 117 m, twisted, 3.9 m pre-bend; Apache-2.0, IEA Wind
# TCP Task 37, see meshes/README.md) inspected by four drones: 3 tower targets and all
# 12 blade sides. The rotor faces -x. The file parks it with blade 1 pointing down along
# the tower, where blade 1's suction side faces the tower under 8 m away (less than the
# 15 m standoff); rotor_azimuth_deg turns the rotor to an inverted "Y" instead (blade 1
# at 60 deg, blade 2 straight up, blade 3 at -60 deg), so no blade faces the tower and
# every side can be scanned. The workspace reaches 290 m for the upright blade's tip.
format_version: "1.0"
name: iea15_mesh_4uav
horizon_s: 420
robustness_threshold: 0.2  # zeta, metres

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

# The camera (docs/camera.md): a 45 MP full-frame inspection camera of the DJI Zenmuse
# P1 class (35.9 x 24 mm sensor, 8192 x 5460 px, 0.7 s fastest interval) with a 50 mm
# lens, on a gimbal that pitches from straight down to straight up (upper blades' edges
# face down: they are seen from below). Yaw limits are a cautious inspection setting.
camera:
  model: full-frame 45 MP, 50 mm lens
  sensor_size_mm: [35.9, 24.0]
  resolution_px: [8192, 5460]
  focal_length_mm: 50.0
  gimbal_pitch_range_deg: [-90.0, 90.0]
  min_trigger_interval_s: 0.7
  max_yaw_rate_degps: 30.0
  max_yaw_acceleration_degps2: 30.0

structure:
  mesh:
    path: meshes/iea15_turbine.glb   # named parts: tower, nacelle, hub, blade_1..3
    scale_m_per_unit: 1.0
    position_m: [0.0, 0.0, 0.0]
    yaw_deg: 0.0
    rotation: clockwise              # seen from upwind; checked against the blunt noses
    rotor_azimuth_deg: 60.0          # blade 1 from straight down, as a parametric turbine's

tasks:
  home_half_size_m: 1.0
  pylon:
    standoff_m: 10.0
    dwell_s: 8.0
    half_size_m: 1.0
    imaging:                 # what every photo must achieve (docs/camera.md)
      max_gsd_mm: 2.0
      forward_overlap: 0.7
      max_incidence_deg: 60.0
      pointing_tolerance_m: 0.5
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
    imaging:                 # what every photo must achieve (docs/camera.md)
      max_gsd_mm: 3.0
      forward_overlap: 0.7
      max_incidence_deg: 60.0
      pointing_tolerance_m: 0.5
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

safety:
  separation_m: 5.0
  obstacle_margin_m: 1.0

solver:
  segment_time_s: 1.0
  sample_period_s: 1.0
