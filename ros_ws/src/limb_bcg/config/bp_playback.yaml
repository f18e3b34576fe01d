# bp_playback: publish a recorded BP bag's PressureChunk stream (see bcg_nodes/nodes/playback.py)
bp_playback:
  ros__parameters:
    bag: ""                 # rosbag2 directory or .mcap file (required)
    topic: ""               # PressureChunk topic in the bag ("" = the only one)
    output_topic: /bp/aortic
    rate: 1.0               # 1.0 = real time; 0 = as fast as the graph consumes (paced)
    loop: false
    start_offset_s: 0.0     # s of the bag's start to skip
    duration_s: 0.0         # s of data to play from the start offset, 0 = to the end
    chunk_size: 0           # samples per message, 0 = as recorded
    publish_clock: true     # /clock at the data time (for use_sim_time)
    clock_rate_hz: 0.0      # /clock rate (Hz of wall time), 0 = once per chunk
    pace_topics: [/bcg/limb]  # rate 0: stay at most max_ahead_s ahead of these streams
    extra_topics: ['']      # chunk streams on the pressure's grid played beside it (e.g. /measured/ecg)
    max_ahead_s: 5.0
    wait_for_subscribers: -1  # -1: the pipeline's 2 subscribers of /bp/aortic; 0: at once
    wait_timeout_s: 10.0    # start anyway (with a warning) after this long without them
    start_settle_s: 3.0     # a subscriber in another process: start this long after they connect
    qos_reliability: reliable
    qos_depth: 1000
