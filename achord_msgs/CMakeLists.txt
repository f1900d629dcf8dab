cmake_minimum_required(VERSION 3.8)
project(achord_msgs)

find_package(ament_cmake REQUIRED)

find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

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
