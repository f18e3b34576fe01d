# One estimated blood-pressure feature of one beat (a field of BpEstimate), with its
# uncertainty and validity. The unit is the feature's, named where BpEstimate declares the
# field (SI: m/s, s, Pa, or dimensionless).

float64 value                 # the estimate, in the feature's SI unit (see BpEstimate); NaN when not valid
float64 sd                    # 1-SD uncertainty of value, same unit; NaN when not valid
bool valid                    # true when value is an estimate; see reason
string reason                 # empty when valid; otherwise why not (e.g. "not in the waves: needs a cuff reading")
bool calibrated               # true when a calibration reading (cuff, tonometer) has been applied to value
