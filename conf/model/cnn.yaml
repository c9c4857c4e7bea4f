family: cnn
name: cnn
net:
  _target_: learn.models.cnn.StrainCNN
  channels: [8, 16, 32, 32]   # conv blocks over the contact window, each halves the length
  kernel_size: 7
  hidden: 256
  dropout: 0.0
  remove_offset: true   # subtract each trace's mean (gauge zero offset)
  n_harmonics: 48       # spectral branch: ring harmonics 2..48 of the trace
  window: 0.5           # conv branch sees the central half revolution (+-90 deg) ...
  decimate: 2           # ... every 2nd sample (0.7 deg)
  gaussian_nll: false   # true: second head, a standard deviation per prediction (Gaussian NLL)
module:
  _target_: learn.models.lightning_module.WearCNN
  optimizer:
    _target_: torch.optim.AdamW
    _partial_: true
    lr: 0.002
    weight_decay: 0.0001
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_epochs}
  target_weights: [1.0, 1.0]  # loss weights of (tread_depth_mm, load_N), standardised targets
