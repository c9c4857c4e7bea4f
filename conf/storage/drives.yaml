# On-disk layout of a drive dataset (learn/dataset/storage.py). Changing any of these changes the data.
drives_per_shard: 10   # whole drives per shard (~5,300 traces, 22 MB at 1024 angles)
n_angles: 1024         # points per revolution of the stored trace
load_grid: 2048        # points per revolution of the contact-load integration grid
store_clean: false     # also store the clean (pre-sensor) traces
