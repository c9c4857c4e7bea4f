# @package hydra.launcher
# One SLURM array job per shard:
#   python scripts/generate.py -m hydra/launcher=slurm shard='range(0,13)' n_traces=100000 \
#       out_dir=/shared/data/strain-100k hydra.launcher.partition=cpu
# then the same command without -m and shard= to write labels, manifest and the MLflow run.
# out_dir: an absolute path on a file system that every node sees.
defaults:
  - submitit_slurm
timeout_min: 30
cpus_per_task: 1      # a shard is single-threaded by design
mem_gb: 4
tasks_per_node: 1
nodes: 1
array_parallelism: 64
