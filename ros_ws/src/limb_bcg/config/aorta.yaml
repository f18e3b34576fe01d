# aorta: pressure chunks -> force BCG (paper eq. 1); SI units
aorta:
  ros__parameters:
    input_topic: /bp/aortic
    output_topic: /bcg/force
    components: true        # also /bcg/force/ascending and /bcg/force/descending
    area_ascending: 5.6e-4  # A_A, m^2 (ascending aorta, 26.7 mm diameter)
    area_descending: 3.3e-4 # A_D, m^2 (proximal descending aorta, 20.6 mm)
    qos_reliability: reliable
    qos_depth: 1000
