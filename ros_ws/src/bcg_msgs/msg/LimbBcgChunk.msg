# A contiguous block of limb-BCG samples from the 5-DOF body + scale model, driven by the
# force BCG. Positive = headward. All arrays have the same length.

std_msgs/Header header        # stamp = time of the first sample; frame_id = subject / source id
float64 sample_rate           # samples per second (Hz)
uint64 first_sample_index     # index of the first sample since the stream began (0-based); a jump is a gap
float64[] scale_displacement  # scale-platform displacement x5 (m), what a weighing scale senses
float64[] wrist_displacement  # arm / wrist displacement x2 (m)
float64[] wrist_acceleration  # arm / wrist acceleration d2x2/dt2 (m/s^2), what a wrist accelerometer senses
