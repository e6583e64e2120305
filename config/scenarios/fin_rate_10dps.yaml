# The paper scenario with the stern planes rate-limited to 10 deg/s (simulator default 30).
# The laws are not told: their fin models keep 30 deg/s.
name: fin_rate_10dps
description: paper scenario, fin rate limit 10 deg/s
scenario:
  duration: 600.0
  sim:
    fin_rate_limit: 0.17453292519943295   # 10 deg/s in rad/s
metric_windows: [[100.0, 600.0]]
