rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 149900000000
  files:
  - duration:
      nanoseconds: 149900000000
    message_count: 1500
    path: representative.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 1500
  relative_file_paths:
  - representative.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1500
    topic_metadata:
      name: /bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  version: 9
