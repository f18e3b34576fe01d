"""Model core of limb-bcg: plain numpy/scipy, no ROS.

Modules (one concept each):

- :mod:`bcg_nodes.core.aorta` -- force BCG from the three aortic pressures (paper eq. 1).
- :mod:`bcg_nodes.core.body` -- the 5-DOF body + scale model, its matrices, state space,
  transfer functions (paper eq. 2), frequency response, modes and DC gains.
- :mod:`bcg_nodes.core.discretisation` -- the body model discretised at a sample rate.
- :mod:`bcg_nodes.core.streaming` -- a chunk-invariant streaming filter running it, carrying
  the physical state.
"""
