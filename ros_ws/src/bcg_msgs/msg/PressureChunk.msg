# A contiguous block of aortic blood-pressure samples at three sites, sampled together.
# Units are SI (REP 103): pressures in pascal (1 mmHg = 133.322 Pa).

std_msgs/Header header        # stamp = time of the first sample; frame_id = subject / source id
float64 sample_rate           # samples per second (Hz), constant within the chunk
uint64 first_sample_index     # index of the first sample since the stream began (0-based); a jump between chunks is a gap
float64[] p0_inlet            # pressure at the aortic root / ascending aorta inlet (Pa)
float64[] p1_arch             # pressure at the aortic arch (Pa); same length as p0_inlet
float64[] p2_outlet           # pressure at the descending aorta outlet, iliac bifurcation (Pa); same length
