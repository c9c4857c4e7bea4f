# @package evaluate
# Breakdown bins of every report (training and evaluation share them).
# Slip-ratio bin edges [-]: hard braking .. near free rolling .. hard driving.
slip_bins: [-1.0, -0.05, -0.02, -0.005, 0.005, 0.02, 0.05, 1.0]
# Load bin edges [N].
load_bins_N: [0.0, 3000.0, 4000.0, 5000.0, 6000.0, 1.0e9]
