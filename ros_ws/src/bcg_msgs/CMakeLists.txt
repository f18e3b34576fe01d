cmake_minimum_required(VERSION 3.8)
project(bcg_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PressureChunk.msg"
  "msg/ForceChunk.msg"
  "msg/LimbBcgChunk.msg"
  "msg/SignalChunk.msg"
  "msg/Wave.msg"
  "msg/WavePair.msg"
  "msg/SignalWaves.msg"
  "msg/BeatFeatures.msg"
  "msg/BpValue.msg"
  "msg/BpEstimate.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
