# The waves of one BCG signal in one beat, with the intervals and wave-to-wave amplitudes
# between consecutive waves.

string signal                 # which signal: scale_displacement, wrist_acceleration or force
string unit                   # unit of every amplitude here: m, m/s^2 or N
Wave[] waves                  # in label order, e.g. I, J, K (scale) or J, K, L (wrist)
WavePair[] pairs              # consecutive pairs, e.g. I-J, J-K
