# uav2 lost, then a new inspection task 1 s later
name: loss_then_task
description: "uav2 lost, then a new inspection task 1 s later"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 12.0, type: lost, drone: uav2}
  - {time_s: 13.0, type: pylon_task, name: extra, centre_m: [-3.0, 2.0, 2.0], half_size_m: 0.25, dwell_s: 3.0}
