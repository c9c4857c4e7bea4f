defaults:
  - cnn
  - _self_
name: cnn_nll
net:
  gaussian_nll: true
