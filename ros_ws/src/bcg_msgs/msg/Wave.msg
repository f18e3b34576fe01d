# One labelled BCG wave (a peak or a valley) in one beat.

int8 VALLEY = -1
int8 PEAK = 1

string label                  # wave name: I, J, K or L
int8 polarity                 # VALLEY or PEAK: what the detector looked for
bool found                    # true when the wave was detected in its search window
string missing_reason         # empty when found; otherwise why not (e.g. "no local minimum in 0.05-0.20 s window")
float64 time_after_onset      # time of the wave after the beat onset (s); NaN when not found
float64 amplitude             # signal value at the wave, in the signal's unit (see SignalWaves.unit); NaN when not found
