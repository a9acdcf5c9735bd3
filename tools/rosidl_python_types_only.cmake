# tools/setup.sh's rosidl builds for the venv (CMAKE_PROJECT_INCLUDE, run right after each
# package's project()): only the C type supports and the Python bindings rclpy loads. The
# C++ generators, which no Python node uses, are dropped from the extensions
# rosidl_generate_interfaces runs; the package's own find_package of the generators is then
# a no-op (ament's config files are included once). `make colcon` builds the C++ types.
find_package(rosidl_default_generators REQUIRED)
list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX
  "^rosidl_(generator|typesupport|typesupport_fastrtps|typesupport_introspection)_cpp:")
