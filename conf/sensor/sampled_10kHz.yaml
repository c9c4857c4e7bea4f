# The default sensor, sampled in time at 10 kHz (a typical in-tyre module) and resampled to angle.
defaults:
  - default
  - _self_
sample_rate_Hz: 10000.0
