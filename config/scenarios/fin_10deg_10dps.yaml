# The paper scenario with the stern planes limited to 10 deg and 10 deg/s (the laws keep
# their 15 deg, 30 deg/s fin model).
name: fin_10deg_10dps
description: paper scenario, fins 10 deg and 10 deg/s
scenario:
  duration: 600.0
  fin_limit_deg: 10.0
  sim:
    fin_rate_limit: 0.17453292519943295   # 10 deg/s in rad/s
metric_windows: [[100.0, 600.0]]
