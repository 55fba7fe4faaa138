# two boxes on uav1's path 0.5 s apart, the second while the first replan is computed
name: obstacles_one_drone
description: "two boxes on uav1's path 0.5 s apart, the second while the first replan is computed"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 9.0, type: obstacle_on_path, name: box1, drone: uav1, at_time_s: 11.0, half_size_m: 0.12}
  - {time_s: 9.5, type: obstacle_on_path, name: box2, drone: uav1, at_time_s: 17.0, half_size_m: 0.12}
