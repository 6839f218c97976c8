# Parameters of gait_phase_node (see the README, "The gait-phase node"). Start it with
#   ros2 run ncd_ros gait_phase_node --ros-args --params-file config/gait_phase.yaml -p model_path:=MODEL
# (or the `gait_phase_node` console script with the same arguments). The namespace defaults to /gait.
/**:
  ros__parameters:
    # gait model file written by `ncd train`; set at run time, the new model is loaded and validated
    # first and the running one is kept if that fails
    model_path: ""
    # joint_names: the JointState names of the model's joints, in the model's joint order (extra joints are
    # ignored); left out so that it defaults to the names the model was trained with. Set it when the robot
    # names its joints otherwise, for example
    #   joint_names: [l_hip_flexion, l_knee_flexion, r_hip_flexion, r_knee_flexion]
    # JointState input (best effort, depth 100; override with qos_overrides./joint_states.subscription.*)
    input_topic: /joint_states
    # no sample for this long -> mode 255 once and a diagnostics WARN (1 .. 60000)
    stale_timeout_ms: 100
    # minimum time a new mode must hold before it is committed; -1 = the model's trained value
    min_dwell_ms: -1.0
    # a stamp gap longer than this restarts the estimator; -1 = the estimator's default (100 ms)
    max_gap_ms: -1.0
    # recent event-to-event delays whose median forecasts the next event (2 .. 100)
    forecast_history: 8
    # /diagnostics period (0.1 .. 60 s)
    diagnostics_period_s: 1.0
