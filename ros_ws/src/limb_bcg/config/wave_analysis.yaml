# wave_analysis: pressure + limb BCG + force -> per-beat I/J/K (scale), J/K/L (wrist) features
wave_analysis:
  ros__parameters:
    pressure_topic: /bp/aortic
    limb_topic: /bcg/limb
    force_topic: /bcg/force
    output_topic: /bcg/beats
    batch_s: 0.1            # analyse once every stream has 0.1 s of new data (0: at once)
    qos_reliability: reliable
    qos_depth: 1000
