rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    limb_bcg.measured_streams: '{"/measured/scale_displacement":{"signal":"scale_displacement","unit":"m","source":"","channels":[],"source_unit":"","gain":null,"axis":null,"axis_estimated":false},"/measured/wrist_acceleration":{"signal":"wrist_acceleration","unit":"m/s^2","source":"","channels":[],"source_unit":"","gain":null,"axis":null,"axis_estimated":false}}'
  duration:
    nanoseconds: 11800000000
  files:
  - duration:
      nanoseconds: 11800000000
    message_count: 180
    path: measured_like.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 180
  relative_file_paths:
  - measured_like.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 60
    topic_metadata:
      name: /bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 60
    topic_metadata:
      name: /measured/scale_displacement
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/SignalChunk
      type_description_hash: 
        RIHS01_d6a5c7b8c38a6ab836392882dfcbf2f37cf474881d76b8d9dbf5f41ceb785233
  - message_count: 60
    topic_metadata:
      name: /measured/wrist_acceleration
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/SignalChunk
      type_description_hash: 
        RIHS01_d6a5c7b8c38a6ab836392882dfcbf2f37cf474881d76b8d9dbf5f41ceb785233
  version: 9
