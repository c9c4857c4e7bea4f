# WLTC class 3b, NEDC and a steady motorway stretch (varied by the driver); choose with cycle=mixed.
names: [wltc_class3b, nedc, constant]
weights: [0.6, 0.2, 0.2]
constant_speed_kmh: 120.0    # speed of the `constant` cycle [km/h]
