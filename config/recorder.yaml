# auv_dive_recorder: record the run to a rosbag2 MCAP bag (python -m auv_dive_bag.recorder
# --ros-args --params-file config/recorder.yaml -p auv_dive_recorder:output:=out/run1).
/**:
  ros__parameters:
    output: ''                   # bag directory to create; '' = auv_dive_<date>_<time>
    topics:                      # the run's topics (relative names; 'name=pkg/msg/Type' ok)
      - clock
      - odom
      - odom_ned
      - diving_state
      - fins
      - sim/truth
      - cmd/pitch_torque
      - cmd/fins
      - cmd/speed
      - reference/depth
      - controller/internals
      - diagnostics
    all_topics: false            # also record every other topic discovered on the graph
    compression: zstd            # MCAP chunk compression: zstd | lz4 | none
    chunk_size: 1048576          # bytes before compression
    max_chunk_interval: 0.5      # s: chunks flushed at least this often (SIGKILL loss bound)
    fsync: false                 # fsync at every flush
    queue_depth: 10000           # subscription depth (keep last): 1 s of stall at 10 kHz
    drain_limit: 200             # messages taken per reader per callback
    nice: 10                     # niceness of the recorder threads (0..19): loop goes first
    discovery_period: 0.5        # s
    controller_params_file: ''   # embedded in the bag (replay/report need it)
    vehicle_params_file: ''
    scenario_file: ''
    scenario: ''
