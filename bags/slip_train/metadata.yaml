rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 29990000000
  files:
  - duration:
      nanoseconds: 29990000000
    message_count: 9000
    path: slip_train.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 9000
  relative_file_paths:
  - slip_train.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 3000
    topic_metadata:
      name: /slip/state
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 3000
    topic_metadata:
      name: /slip/control
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 3000
    topic_metadata:
      name: /slip/mode
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/UInt8
      type_description_hash: 
        RIHS01_6138bd83d8c3569cb80a667db03cfc1629f529fee79d944c39c34e352e72f010
  version: 9
