# body: force BCG -> limb BCG through the discretised 5-DOF model (paper Table 1, SI units)
body:
  ros__parameters:
    input_topic: /bcg/force
    output_topic: /bcg/limb
    m1: 9.0      # kg, head + upper torso
    m2: 8.0      # kg, arms
    m3: 23.0     # kg, internal organs
    m4: 25.0     # kg, legs
    m5: 2.5      # kg, scale platform
    c12: 271.0   # N*s/m
    c13: 53.0
    c14: 1056.0
    c34: 32.0
    c45: 1141.0
    c5: 722.0
    k12: 40700.0   # N/m
    k13: 3150.0
    k14: 31300.0
    k34: 2280.0
    k45: 425300.0
    k5: 833000.0
    qos_reliability: reliable
    qos_depth: 1000
