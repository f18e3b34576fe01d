rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 24800000000
  files:
  - duration:
      nanoseconds: 24800000000
    message_count: 2500
    path: cohort.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 2500
  relative_file_paths:
  - cohort.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 125
    topic_metadata:
      name: /subject_01/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_02/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_03/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_04/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_05/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_06/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_07/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_08/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_09/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_10/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_11/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_12/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_13/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_14/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_15/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_16/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_17/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_18/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_19/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  - message_count: 125
    topic_metadata:
      name: /subject_20/bp/aortic
      offered_qos_profiles: []
      serialization_format: cdr
      type: bcg_msgs/msg/PressureChunk
      type_description_hash: 
        RIHS01_fef31507885a37b1583819c03f45fd1bd9d163b440066d142e9c5327a288820d
  version: 9
