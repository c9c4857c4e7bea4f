# Driving cycles of the drives (learn/dataset/cycles; tables with their sources in the package).
# A drive picks a cycle by weight and a window of drive.duration_s from it (repeated end to end).
names: [wltc_class3b]
weights: [1.0]
constant_speed_kmh: 100.0    # speed of the `constant` cycle, if named [km/h]
