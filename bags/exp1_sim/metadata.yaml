rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    recorded_by: dia10-bag record
  duration:
    nanoseconds: 9798509484
  files:
  - duration:
      nanoseconds: 9798509484
    message_count: 4416
    path: exp1_sim.mcap
    starting_time:
      nanoseconds_since_epoch: 1797282116583255831
  message_count: 4416
  relative_file_paths:
  - exp1_sim.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797282116583255831
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 4167
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 1
    topic_metadata:
      name: /sim_camera/scenario_start
      offered_qos_profiles: ''
      serialization_format: cdr
      type: std_msgs/msg/Header
      type_description_hash: 
        RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01
  - message_count: 124
    topic_metadata:
      name: /camera/depth/image_raw
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 1\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 2"
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 124
    topic_metadata:
      name: /camera/depth/camera_info
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 1\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 2"
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  version: 8
