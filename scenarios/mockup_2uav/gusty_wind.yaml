# Light turbulence all along, and a 4 s gust pushing +x at 10-14 s, beyond what the
# older uav2 (0.6 m/s^2 in x) can hold: it is blown off course on its way from pylon_1
# to pylon_2 (window 13-16 s in the PyVRP allocation) and misses the old schedule.
name: gusty_wind
description: strong +x gust 10-14 s
format_version: "1.0"
mission: mockup_2uav
seed: 1
step_s: 0.05                  # integration step, s (divides the plan sample period 0.5 s)
tracking:
  natural_frequency_radps: 2.0
  damping_ratio: 0.9
triggers:
  delay_s: 2.0                # replan once a drone has been held this long
  monitor_period_s: 1.0       # predicted-robustness check period
  min_interval_s: 4.0         # between robustness-triggered replans
  max_replans: 5
  latency_s: 1.0              # the new plan starts this much later (rounded up to the 1 s grid)
replan:
  max_iterations: 300
  tolerance: 1.0e-4
wind:
  mean_mps2: [0.0, 0.0, 0.0]
  gust_std_mps2: [0.05, 0.05, 0.03]
  correlation_time_s: 3.0
events:
  - {time_s: 10.0, type: gust, duration_s: 4.0, mean_mps2: [0.45, 0.0, 0.0], std_mps2: [0.25, 0.25, 0.1]}
