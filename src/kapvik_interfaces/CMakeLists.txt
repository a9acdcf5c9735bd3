cmake_minimum_required(VERSION 3.8)
project(kapvik_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/NamedConfiguration.msg"
  "msg/PlannerStatus.msg"
  "msg/ControllerState.msg"
  "msg/PlantStatus.msg"
  "msg/Payload.msg"
  "msg/JointPower.msg"
  "msg/ControllerReference.msg"
  "srv/MoveToConfiguration.srv"
  "srv/ListConfigurations.srv"
  "srv/RunSimulation.srv"
  "srv/SetPayload.srv"
  "srv/SetAttitude.srv"
  "srv/MoveToJoints.srv"
  "srv/MoveToPose.srv"
  "srv/RunMission.srv"
  "action/MoveToConfiguration.action"
  "action/RunMission.action"
  "action/MoveToJoints.action"
  "action/MoveToPose.action"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs trajectory_msgs
)

# The type supports compiled as unity builds (CMake's UNITY_BUILD: one translation unit per
# library instead of one per interface, each parsing the same headers): `make colcon`'s
# build of this package 71 s -> 52 s on 2 cores with batches of 8 interfaces, and its
# compiles 27.2 -> 20.9 s of CPU with one batch (UNITY_BUILD_BATCH_SIZE 0). Not the C
# generator's library, whose per-interface description files define the same static names.
foreach(library rosidl_typesupport_c rosidl_typesupport_cpp rosidl_typesupport_fastrtps_c
    rosidl_typesupport_fastrtps_cpp rosidl_typesupport_introspection_c
    rosidl_typesupport_introspection_cpp rosidl_generator_py)
  if(TARGET ${PROJECT_NAME}__${library})
    set_target_properties(${PROJECT_NAME}__${library} PROPERTIES
      UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
