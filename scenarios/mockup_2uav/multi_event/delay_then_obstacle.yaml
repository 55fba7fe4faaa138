# uav1 held 6 s from 5 s, then a box on uav2's path at 7 s
name: delay_then_obstacle
description: "uav1 held 6 s from 5 s, then a box on uav2's path at 7 s"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 5.0, type: delay, drone: uav1, duration_s: 6.0}
  - {time_s: 7.0, type: obstacle_on_path, name: box1, drone: uav2, at_time_s: 11.0, half_size_m: 0.12}
