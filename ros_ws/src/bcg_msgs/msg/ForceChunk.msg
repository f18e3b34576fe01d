# A contiguous block of force-BCG samples: the net force the aortic blood-pressure gradients
# exert on the body (paper eq. 1, F = A_D (P1 - P2) - A_A (P0 - P1)), acting on the head and
# upper torso. Positive = headward. The same type carries the ascending-only and
# descending-only components on their own topics.

std_msgs/Header header        # stamp = time of the first sample; frame_id = subject / source id
float64 sample_rate           # samples per second (Hz)
uint64 first_sample_index     # index of the first sample since the stream began (0-based); a jump is a gap
float64[] force               # force BCG (N), positive headward
