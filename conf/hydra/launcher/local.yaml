# @package hydra.launcher
# The submitit path on this machine (the launcher test, and a dry run of the cluster path):
#   python scripts/generate.py -m hydra/launcher=local shard='range(0,4)' n_traces=...
defaults:
  - submitit_local
timeout_min: 30
cpus_per_task: 1
mem_gb: 4
