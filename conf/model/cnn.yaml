family: cnn
name: cnn
net:
  _target_: learn.cnn.StrainCNN
  channels: [16, 32, 48, 64, 64]
  kernel_size: 7
  hidden: 128
  dropout: 0.0
  remove_offset: true   # subtract each trace's mean (gauge zero offset)
  gaussian_nll: false   # true: second head, a standard deviation per prediction (Gaussian NLL)
module:
  _target_: learn.cnn.WearCNN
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
