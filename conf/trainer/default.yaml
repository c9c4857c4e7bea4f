_target_: lightning.pytorch.Trainer
accelerator: auto      # CPU here, a GPU unchanged elsewhere
devices: 1
max_epochs: 14
min_epochs: 1
deterministic: true
gradient_clip_val: 1.0
accumulate_grad_batches: 1   # optimiser step every N batches (N processes of DDP take the same steps)
log_every_n_steps: 20
enable_progress_bar: true
enable_model_summary: false
num_sanity_val_steps: 0
