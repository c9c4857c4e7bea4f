# Predict tread depth [mm] and load [N] from strain traces with an exported model:
#   python scripts/predict.py model=runs/latest/export/cnn.onnx input=traces.npz output=pred.csv
# model: .onnx or .pt2 (CNN from scripts/export.py), .skops (feature model with its card).
model: ???
# .npz with strain [N, K] (dimensionless), pressure_kPa [N], speed_kmh [N] (optional phi_rad
# [K]); or .csv / .parquet with columns pressure_kPa, speed_kmh, strain_0..strain_{K-1}.
# Or a gauge recording: an .npz with signal (1-D strain [-]), sample_rate_Hz, pressure_kPa
# (optional speed_kmh channel, drive_id, adc_full_scale), or a drive dataset made with stream=true.
input: ???
# CSV, one row per trace (refused if it is the input file).
output: ???
# Traces with fewer angles than this are refused instead of resampled to the model's grid.
min_angles: 256
# Traces read, checked and predicted at a time: memory stays the same for any number of traces.
batch_size: 1024
# A model without its card (<stem>.card.json) is refused: the card holds the training ranges the
# inputs are checked against. true predicts anyway, without range checks, and says so.
allow_missing_card: false
# Stream front end for a recording (learn/signal/settings.py, docs/export.md "Predict on a recording").
frontend:
  threshold_fraction: 0.3    # passage threshold: fraction of the peak level above the baseline [-] (= the sensor model's)
  level_passages: 8          # running peak level: median peak of this many last passages [-]
  min_level_ue: 300.0        # no passage sought below this peak level [microstrain]
  min_pulse_s: 0.0004        # shorter above the threshold: a spike (never under 4 samples) [s]
  max_pulse_s: 0.5           # longer: a wheel standing on the gauge [s]
  min_peak_fraction: 0.5     # a passage's peak reaches this fraction of the level [-]
  spike_sigma: 10.0          # spike: off the median of 3 by this many noise RMS ... [-]
  spike_fraction: 0.05       # ... and by this fraction of the peak level [-]
  min_period_s: 0.02         # plausible revolution periods [s] (350 km/h ..
  max_period_s: 1.5          # .. about 4.6 km/h)
  max_accel_mps2: 10.0       # largest wheel-speed change between intervals, as an acceleration [m/s^2] ..
  max_speed_change: 0.3      # .. and never more than this relative change [-]
  duty_tolerance: 0.25       # passage duration / period within this of its running median [-]
  rolling_radius_m: 0.308    # speed = 2 pi r / period without a speed channel [m]
  reference_offset_deg: 0.0  # training traces' phi = 0 after the threshold midpoint [deg]: 0 for sensor.trigger=passage

# Tyre tracking (learn/deploy/life_runtime.py) with a drive model: tracker.json from scripts/export.py;
# the input then also gives tyre_id and odometer_km per trace (optional installed_depth_mm), and the
# output has one row per drive with the tracked depth, wear rate and forecast odometer at the limits.
tracker: null
state_in: null    # resume the tyres from this state file (a state_out of an earlier run)
state_out: null   # save the tyres' states after their last drive (.json)

defaults:
  - _self_
  - override hydra/job_logging: stdout
  - override hydra/help: predict   # conf/hydra/help/predict.yaml: --help

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
