# A compact (C-segment) front-wheel-drive hatchback on 205/55R16, e.g. a VW Golf VII 1.4 TSI
# (learn/dataset/vehicle.py; sources and reasoning in docs/dataset.md, "Drive datasets").
name: compact_205_55r16
mass_kg: 1375.0              # 1300 kg kerb + 75 kg driver (EU mass in running order convention)
wheelbase_m: 2.637           # Golf VII
cg_to_front_axle_m: 1.055    # 60 % of the static load on the front axle (FWD, transverse engine)
cg_height_m: 0.55            # C-segment hatchback, laden with a driver
drag_area_m2: 0.65           # C_d ~0.29 x frontal area ~2.2 m^2
rolling_resistance: 0.010    # passenger-car tyre on asphalt (EU label classes C-D)
air_density_kg_m3: 1.2       # 20 degC, sea level
driven_axle: front           # front | rear
brake_balance_front: 0.7     # ideal front share at 0.5 g: (l_r + 0.5 h) / L = 0.70
instrumented_wheel: front_left   # front_left | front_right | rear_left | rear_right
