cmake_minimum_required(VERSION 3.8)
project(achord_msgs)

find_package(ament_cmake REQUIRED)

find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# A workspace whose nodes are all Python needs the C and Python interfaces and the C type
# supports only: ACHORD_MSGS_PYTHON_ONLY (set in the workspace's colcon.meta) leaves the C++
# generator and the three C++ type supports out of rosidl_generate_interfaces, about half of
# this package's build. OFF (the default, what the package gets when built on its own, e.g.
# for a release) generates everything rosidl_default_generators has, C++ included.
option(ACHORD_MSGS_PYTHON_ONLY
  "Generate only the C and Python interfaces (what rclpy needs), not the C++ ones" OFF)
if(ACHORD_MSGS_PYTHON_ONLY)
  # The generators register themselves on this extension point when found (the message
  # packages we depend on find the C++ ones too); keep every one but the C++ ones.
  set(_generators "")
  foreach(_extension IN LISTS AMENT_EXTENSIONS_rosidl_generate_idl_interfaces)
    if(NOT _extension MATCHES "^rosidl_(generator|typesupport|typesupport_fastrtps|typesupport_introspection)_cpp:")
      list(APPEND _generators "${_extension}")
    endif()
  endforeach()
  set(AMENT_EXTENSIONS_rosidl_generate_idl_interfaces ${_generators})
  message(STATUS "achord_msgs: C and Python interfaces only (ACHORD_MSGS_PYTHON_ONLY)")
endif()

# Every interface file in msg/ and srv/ is generated: packages add their types by adding a
# file, and CONFIGURE_DEPENDS makes an incremental `colcon build` pick new files up.
file(GLOB _interfaces RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg"
  "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
list(SORT _interfaces)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_interfaces}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)

# achord_msgs.names: the names of the enumeration constants, for logs and reports. One module
# installed beside the generated Python package (ament_python_install_package would install a
# second achord_msgs package over the generated one).
install(FILES python/names.py DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}")

if(BUILD_TESTING)
  find_package(ament_cmake_pytest REQUIRED)
  ament_add_pytest_test(test_interfaces test/test_interfaces.py TIMEOUT 120)
endif()

ament_package()
