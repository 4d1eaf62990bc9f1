# Generated from pronghorn.comm.messages (schema version 2): do not edit.
cmake_minimum_required(VERSION 3.8)
project(pronghorn_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/HapticCommand.msg"
  "msg/VelocityCommand.msg"
  "msg/ModeCommand.msg"
  "msg/ActionCommand.msg"
  "msg/EStop.msg"
  "msg/LeaseRequest.msg"
  "msg/Status.msg"
  DEPENDENCIES geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
