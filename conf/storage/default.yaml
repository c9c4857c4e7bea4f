# On-disk layout (learn/dataset/storage.py, docs/dataset.md). Changing any of these changes the data.
shard_size: 8192       # traces per shard (a power of two keeps every shard a balanced Sobol' net)
n_angles: 1024         # points per revolution of the stored trace
load_grid: 2048        # points per revolution of the contact-load integration grid
store_clean: false     # also store the clean (pre-sensor) traces, shard-*.clean.npy
