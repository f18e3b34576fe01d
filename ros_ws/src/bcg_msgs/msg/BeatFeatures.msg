# Per-beat wave analysis: the I/J/K waves of the scale BCG, the J/K/L waves of the wrist
# acceleration BCG and the I/J/K waves of the force BCG, timed from the beat onset (the foot
# of the aortic-root pressure P0).

std_msgs/Header header        # stamp = time of the beat onset; frame_id = subject / source id
uint64 beat_index             # beats since the analysis began (0-based; continues over gaps;
                              # a restarted analysis node starts at 0 again: onset_sample_index
                              # identifies a beat across restarts)
uint64 onset_sample_index     # sample index of the beat onset in the pressure stream
float64 onset_time            # beat onset (s since the stream's first sample)
float64 duration              # onset to next onset (s)
bool valid                    # false when the beat overlaps a flagged span (gap, artefact); see invalid_reason
string invalid_reason         # empty when valid
SignalWaves scale             # scale displacement: I (valley), J (peak), K (valley)
SignalWaves wrist             # wrist acceleration: J (peak), K (valley), L (peak)
SignalWaves force             # force BCG: I (valley), J (peak), K (valley)
