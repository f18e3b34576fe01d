# wave_analysis: pressure + limb BCG + force -> per-beat I/J/K (scale), J/K/L (wrist) features
wave_analysis:
  ros__parameters:
    pressure_topic: /bp/aortic
    limb_topic: /bcg/limb
    force_topic: /bcg/force
    output_topic: /bcg/beats
    qos_reliability: reliable
    qos_depth: 1000
