# Multi-node DDP under Slurm, NCCL. UNTESTED here (no cluster, no GPU): the pattern of `ddp_cpu`.
# Slurm starts every process (srun, one task per GPU); Lightning's SLURMEnvironment reads
# SLURM_NTASKS (world size), SLURM_PROCID (global rank), SLURM_LOCALID (local rank),
# SLURM_NODEID (node rank) and SLURM_NODELIST (MASTER_ADDR = first node; MASTER_PORT from
# SLURM_JOB_ID) and launches nothing itself. Requirements: num_nodes = --nodes,
# devices = --ntasks-per-node = GPUs per node, and a fixed hydra.run.dir on a shared file system
# (every rank computes its own ${now:...}). The sbatch script is in docs/scaling.md.
defaults:
  - default
accelerator: gpu
devices: 4
num_nodes: 2
strategy:
  _target_: lightning.pytorch.strategies.DDPStrategy
  process_group_backend: nccl
sync_batchnorm: true
