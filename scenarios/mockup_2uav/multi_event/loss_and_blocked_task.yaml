# uav2 lost and a box over pylon_3's target 2 s later: pylon_3 is impossible unless already inspected
name: loss_and_blocked_task
description: "uav2 lost and a box over pylon_3's target 2 s later: pylon_3 is impossible unless already inspected"
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05
triggers: {monitor_period_s: 1.0, min_interval_s: 4.0, latency_s: 1.0}
wind: {gust_std_mps2: [0.05, 0.05, 0.03], correlation_time_s: 3.0}
events:
  - {time_s: 9.0, type: lost, drone: uav2}
  - {time_s: 11.0, type: obstacle, name: scaffold, min_m: [0.9, -0.3, 2.1], max_m: [1.4, 0.3, 2.7]}
