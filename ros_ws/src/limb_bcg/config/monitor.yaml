# Parameters of the limb-bcg monitor node (bcg_nodes/nodes/monitor.py), at their defaults.
#   python -m bcg_nodes.nodes.monitor --ros-args --params-file ros_ws/src/limb_bcg/config/monitor.yaml
monitor:
  ros__parameters:
    # topics to watch; '*' = every topic of a bcg_msgs type found in the graph, and
    # /diagnostics. Or name them, e.g. ['/bp/aortic', '/bcg/limb', '/bcg/beats', '/diagnostics']
    topics: ['*']
    window_s: 5.0          # sliding window of rates and latency percentiles (s)
    refresh_s: 1.0         # display period (s, steady time)
    json: false            # true: one JSON line per refresh on stdout instead of the table
    # reliable: subscribe reliable, best effort only where a publisher is best effort;
    # best_effort: subscribe every topic best effort (connects to publishers of either kind)
    qos_reliability: reliable
    qos_depth: 1000        # history depth of the subscriptions (messages)
