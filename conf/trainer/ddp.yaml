# Multi-GPU data parallel on one node, NCCL. UNTESTED here (no GPU): the same pattern as
# `ddp_cpu` (tested), with GPUs, NCCL and synchronised BatchNorm.
#   python scripts/train.py trainer=ddp trainer.devices=4
# Lightning relaunches the script per rank with the same Hydra run dir. docs/scaling.md.
defaults:
  - default
accelerator: gpu
devices: 2
num_nodes: 1
strategy:
  _target_: lightning.pytorch.strategies.DDPStrategy
  process_group_backend: nccl
sync_batchnorm: true
