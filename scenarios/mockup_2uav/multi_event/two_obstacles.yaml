# issue 21: boxes on uav1's path at 6 s and on uav2's at 8 s (2 s apart, two drones)
name: two_obstacles
description: "issue 21: boxes on uav1's path at 6 s and on uav2's at 8 s (2 s apart, two drones)"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 6.0, type: obstacle_on_path, name: box1, drone: uav1, at_time_s: 10.0, half_size_m: 0.12}
  - {time_s: 8.0, type: obstacle_on_path, name: box2, drone: uav2, at_time_s: 12.0, half_size_m: 0.12}
