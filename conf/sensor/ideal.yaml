# A perfect sensor: stored traces equal the clean model strain (as float32), phi = 0 at the contact centre
# (a perfect angle encoder; a model for recordings needs trigger: passage).
noise_ue_rms: 0.0
gain_error_pct_rms: 0.0
offset_ue_rms: 0.0
drift_ue_rms: 0.0
trigger_jitter_deg_rms: 0.0
sample_rate_Hz: null
trigger: contact
