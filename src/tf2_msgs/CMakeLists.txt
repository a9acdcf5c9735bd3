cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# The ROS 2 Jazzy definition of TFMessage, byte for byte (see README.md): the same package
# name and fields, so the type hash equals that of ros-jazzy-tf2-msgs.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# KAPVIK_PYTHON_TYPES_ONLY (tools/setup.sh's build for the venv): only the C type supports and
# the Python bindings rclpy loads; the C++ generators, which no Python node uses, are dropped
# from the extensions rosidl_generate_interfaces runs.
option(KAPVIK_PYTHON_TYPES_ONLY "Generate the C and Python interfaces, not the C++ ones" OFF)
if(KAPVIK_PYTHON_TYPES_ONLY)
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX
    "^rosidl_(generator|typesupport|typesupport_fastrtps|typesupport_introspection)_cpp:")
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
