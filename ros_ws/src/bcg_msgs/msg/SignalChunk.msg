# A contiguous block of samples of one measured signal (issue 16: measured limb BCG, ECG).
# Which signal it is and its SI unit are given by the topic (/measured/scale_displacement: m,
# /measured/scale_force: N, /measured/wrist_acceleration: m/s^2 along the head-to-foot axis,
# /measured/ecg: V) and by the bag's metadata (custom_data limb_bcg.measured_streams: the
# source, channel(s), source unit, gain and axis of each topic).

std_msgs/Header header        # stamp = time of the first sample; frame_id = subject / source id
float64 sample_rate           # samples per second (Hz)
uint64 first_sample_index     # index of the first sample since the stream began (0-based); a jump is a gap
float64[] samples             # the signal, in the SI unit of its topic
