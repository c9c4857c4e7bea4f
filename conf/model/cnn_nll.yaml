# The CNN with a second head, a standard deviation per prediction, trained with the beta-NLL
# (beta = 1: the mean gets the MSE's gradient, so the point estimates are as good as model=cnn's,
# while the variance head learns each trace's uncertainty). `make run` trains this one CNN: it is
# the per-trace headline, the exported cnn.onnx and the drive models' per-trace estimator.
defaults:
  - cnn
  - _self_
name: cnn_nll
net:
  gaussian_nll: true
module:
  nll_beta: 1.0
