# measured_analysis: measured BCG (+ ECG or BP) -> per-beat waves (/measured/beats) and N-beat
# gated ensembles (/measured/ensemble); docs/measured.md
measured_analysis:
  ros__parameters:
    streams: [ecg, scale, wrist]  # the streams the recording has (ecg, bp, scale, wrist)
    reference: auto         # auto (ECG R, else BP foot, else BCG J), ecg_r, bp_onset, bcg_j
    reference_signal: ''    # bcg_j: scale or wrist ('' = scale when there is one)
    ensemble_beats: 10      # valid beats per gated ensemble average
    ecg_topic: /measured/ecg
    bp_topic: /bp/aortic
    scale_topic: /measured/scale_displacement
    wrist_topic: /measured/wrist_acceleration
    output_topic: /measured/beats
    ensemble_topic: /measured/ensemble
    qos_reliability: reliable
    qos_depth: 1000
