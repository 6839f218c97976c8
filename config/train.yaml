# Training configuration for `ncd train --config config/train.yaml` (every key optional; these are the defaults).
# The search fits each combination of bases x windows_s x cluster_fractions per channel on the first
# 1 - validation_fraction of the training window, scores it by three folds in time (each third of the window scored
# with names and offsets learned on the other two), and keeps the best; one value per list means no search.
preset: auto                      # auto | 2-mode | 4-mode | 6-mode (each with its own search space, below)
# The search space defaults to the preset's (ncd_ros/gait/presets.py); the values of `auto` are:
# bases: [constant+linear, constant+linear+quadratic:squares]   # lifts (terms: constant, linear, quadratic[:squares], cubic[:squares], trig[:freq])
# windows_s: [0.05, 0.08, 0.12]     # local Koopman window lengths (s)
# cluster_fractions: [0.01, 0.02, 0.04]   # HDBSCAN min cluster size as a fraction of the window count
step_s: 0.02                      # window spacing (s)
ridge: 0.001                      # ridge of the per-window fits
velocity_window_s: 0.04           # causal velocity estimate: least-squares slope over this much history
offset_time_constant_s: 4.0       # joint-offset tracker: drifts slower than this are removed (0: angles as measured)
dwell_options_s: [0.0, 0.01, 0.02]   # minimum dwell before a switch commits (chosen by the search)
validation_fraction: 0.3
tolerance_s: 0.15                 # event matching tolerance used for naming and scoring
random_state: 0
# joint_names: [left_hip, left_knee, right_hip, right_knee]   # the bag's joint names (left hip/knee, right hip/knee)
# joint_topic: /joint_states
# transition_names: {left1->left2: left_heel_strike}          # names when the training window has no contact truth
