# Parameters of the limb-bcg recorder node (bcg_nodes/nodes/recorder.py): records the model
# graph's streams and diagnostics into a crash-safe rosbag2 MCAP bag. The bag directory is
# given on the command line, because it must be new for every run:
#
#   python -m bcg_nodes.nodes.recorder --ros-args \
#       --params-file ros_ws/src/limb_bcg/config/recorder.yaml -p output:=recordings/run1
#
# A killed recorder loses at most ~1.5 x flush_interval_s of messages; `bcg bag repair`
# turns what it left into a complete bag.
recorder:
  ros__parameters:
    # output: recordings/run1       # required: bag directory (must not exist unless overwrite)
    overwrite: false
    # Topics to record by name; regex adds every topic whose name matches (re.search).
    # Leave both out (topics empty, regex '') to record every topic.
    topics:
      - /bp/aortic
      - /bcg/force
      - /bcg/force/ascending
      - /bcg/force/descending
      - /bcg/limb
      - /bcg/beats
      - /diagnostics
    regex: ''
    exclude: /rosout|/parameter_events   # never record these (unless listed in topics)
    discovery_period_s: 1.0              # s (wall time) between looks for new topics
    flush_interval_s: 0.5                # s (wall time) a message may wait in memory
    qos_depth: 1000                      # subscription history depth (messages)
