# ROS 2 build of the pendubot_msgs interfaces (not used by the Rust build).
cmake_minimum_required(VERSION 3.8)
project(pendubot_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/StateEstimate.msg"
  "msg/SupervisorStatus.msg"
  "msg/TorqueCommand.msg"
  "msg/DisturbanceRequest.msg"
  "msg/DisturbanceAck.msg"
  "msg/Setpoint.msg"
  "srv/SetSetpoint.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
