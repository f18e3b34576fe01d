# Blood-pressure features estimated from one beat's BCG waves (issue 17), one message per
# input BeatFeatures: aortic pulse wave velocity, pulse transit time, pulse pressure and its
# amplification and, once a cuff reading has calibrated them, diastolic / mean / systolic
# pressure. Units are SI (REP 103): m/s, s, Pa (1 mmHg = 133.322 Pa).

std_msgs/Header header        # stamp = time of the beat onset (the input beat's); frame_id = subject / source id
uint64 beat_index             # the input beat's beat_index
uint64 onset_sample_index     # the input beat's onset sample index (identifies the beat across restarts)
float64 onset_time            # beat onset (s since the stream's first sample), the input beat's
string estimator              # ridge (data-driven regression) or model (model-based inversion)
string sensor                 # the BCG the estimate reads: scale, wrist or both
uint32 n_beats                # beats behind this estimate (1 per beat; the ensemble size for model)
float64 heart_rate_bpm        # heart rate of the beat (bpm, beats per minute)
bool valid                    # false when the input beat was invalid or pwv is not valid; see invalid_reason
string invalid_reason         # empty when valid
BpValue pwv                   # aortic pulse wave velocity (m/s)
BpValue ptt                   # pulse transit time, aortic root to outlet (s)
BpValue pp                    # aortic-root pulse pressure (Pa)
BpValue ppa                   # pulse pressure amplification, outlet PP / root PP (dimensionless)
BpValue dbp                   # diastolic pressure (Pa): valid only after a cuff calibration
BpValue mbp                   # mean pressure (Pa), dbp + pp/3: valid only after a cuff calibration
BpValue sbp                   # systolic pressure (Pa), dbp + pp: valid only after a cuff calibration
