# a box 1.5 s ahead of uav1: flying on during the replan latency would be unsafe
name: obstacle_ahead
description: "a box 1.5 s ahead of uav1: flying on during the replan latency would be unsafe"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 10.0, type: obstacle_on_path, name: box1, drone: uav1, at_time_s: 11.5, half_size_m: 0.12}
