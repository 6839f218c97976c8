# Parameters of gait_phase_node (see the README, "gait_phase_node").
/**:
  ros__parameters:
    model_path: ""
