rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 149999867392
  files:
  - duration:
      nanoseconds: 149999867392
    message_count: 33750
    path: rover_slice.mcap
    starting_time:
      nanoseconds_since_epoch: 1536097411110763008
  message_count: 33750
  relative_file_paths:
  - rover_slice.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1536097411110763008
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 30000
    topic_metadata:
      name: /imu/data_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 750
    topic_metadata:
      name: /fix
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/NavSatFix
      type_description_hash: 
        RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404
  - message_count: 3000
    topic_metadata:
      name: /odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  version: 9
