# Multi-GPU data parallel. Lightning relaunches the script per rank with the same Hydra run dir.
defaults:
  - default
accelerator: gpu
devices: 2
strategy: ddp
sync_batchnorm: true
