# a box on uav1's path, then uav2 lost 1 s later, while the replan is computed
name: obstacle_then_loss
description: "a box on uav1's path, then uav2 lost 1 s later, while the replan is computed"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 10.0, type: obstacle_on_path, name: box1, drone: uav1, at_time_s: 10.8, half_size_m: 0.12}
  - {time_s: 10.5, type: lost, drone: uav2}
