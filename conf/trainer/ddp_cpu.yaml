# Data-parallel training on CPU: 2 processes on one machine, gloo (tests/experiment/test_ddp.py).
#   python scripts/train.py trainer=ddp_cpu
# Lightning relaunches the script for ranks 1.. with the same arguments and the same Hydra run
# dir; rank 0 opens the one MLflow run, saves the one checkpoint and evaluates. Each process
# reads a disjoint shard (DistributedSampler), and `data.batch_size` is per process, so a step
# averages the gradients of 2 x batch_size traces. `torch_threads` is per process: give each
# cores / devices (`torch_threads=1` on a 2-core machine). BatchNorm statistics stay per
# process (SyncBatchNorm needs GPUs). docs/scaling.md.
defaults:
  - default
accelerator: cpu
devices: 2
num_nodes: 1
strategy:
  _target_: lightning.pytorch.strategies.DDPStrategy
  process_group_backend: gloo
sync_batchnorm: false
