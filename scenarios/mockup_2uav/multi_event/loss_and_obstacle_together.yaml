# uav1 lost and a box on uav2's path at the same instant
name: loss_and_obstacle_together
description: "uav1 lost and a box on uav2's path at the same instant"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 16.0, type: lost, drone: uav1}
  - {time_s: 16.0, type: obstacle_on_path, name: box1, drone: uav2, at_time_s: 20.0, half_size_m: 0.12}
