# Strain-gauge sensor model (learn/dataset/sensor.py; reasoning in docs/dataset.md). Zero disables a term.
noise_ue_rms: 5.0            # white noise: gauge + bridge amplifier + ADC in a rotating wheel
gain_error_pct_rms: 1.0      # gauge-factor tolerance and bonding / strain-transfer spread
offset_ue_rms: 20.0          # zero offset after bonding, mounting and thermal output
drift_ue_rms: 2.0            # slow baseline wander over one revolution (end to end)
trigger_jitter_deg_rms: 0.2  # angle error of the gauge's samples (~1 mm at the tread); passage: taken out by the trigger
sample_rate_Hz: null         # null: sample on the angle grid; e.g. 10000 for a time-sampled gauge
trigger: passage             # phi = 0 of a stored trace: its detected contact passage (as a front end finds it), or contact (the geometric centre)
