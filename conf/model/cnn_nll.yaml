# The CNN with a second head, a standard deviation per prediction (Gaussian NLL). `make run`
# trains this one CNN: the per-trace headline, the exported cnn.onnx and the drive models'
# per-trace estimator (model=cnn, the same net with an MSE loss, is kept for comparison).
defaults:
  - cnn
  - _self_
name: cnn_nll
net:
  gaussian_nll: true
