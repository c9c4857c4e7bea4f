# The dataset written by `python scripts/generate.py out_dir=data/strain-default` (learn.dataset.open_dataset),
# split by wear level; the CNN trains on it through Lightning's loaders (learn.experiment.datamodule).
_target_: learn.experiment.wear_data.WearData
path: ${paths.data_dir}/strain-default
batch_size: 128
num_workers: 0          # 0 on the 2-core machines; raise on bigger hosts (workers re-open the memmap)
max_train_traces: null  # cap for quick runs (seeded subsample)
norm_traces: 8192       # training traces used for the CNN's normalisation constants
seed: ${seed}
# Check the SHA-256 of every dataset file before use (once per dataset, cached in .verified.json).
verify_checksums: true
