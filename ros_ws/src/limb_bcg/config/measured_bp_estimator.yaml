# measured_bp_estimator: the bp_estimator on the measured beats (/measured/beats ->
# /measured/bp_estimate); docs/bp_estimation.md
measured_bp_estimator:
  ros__parameters:
    estimator: ridge        # ridge (data-driven regression) or model (model-based inversion)
    sensor: wrist           # the BCG read: scale, wrist or both
    model_file: ''          # ridge: a trained model (bcg estimate train); '' = the shipped one
    body: []                # model: the person's body, e.g. ['k5=900e3'] (bcg fit); [] = Table 1
    body_prior: table1      # model: the body as Table 1 (table1) or unknown (marginalise)
    ensemble_beats: 10      # model: the last valid beats inverted together (1-100)
    readings: []            # calibration readings, e.g. ['t=30,sbp=120,dbp=80,unit=mmHg']
    input_topic: /measured/beats
    output_topic: /measured/bp_estimate
    qos_reliability: reliable
    qos_depth: 1000
