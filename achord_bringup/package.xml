<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>achord_bringup</name>
  <version>0.1.0</version>
  <description>
    Robot bring-up: all of one robot's ACHORD nodes in one process (one DDS participant).
  </description>
  <maintainer email="achord-maintainers@example.org">ACHORD maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>achord_common</exec_depend>
  <exec_depend>achord_data_reporter</exec_depend>
  <exec_depend>achord_mm_bridge</exec_depend>
  <exec_depend>achord_comms_model</exec_depend>
  <exec_depend>achord_behaviors</exec_depend>
  <exec_depend>achord_ncds</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- launch/*.launch.py (ROS 2 from apt; the PyPI wheels have no launch, `robot` works alone) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>achord_msgs</test_depend>
  <test_depend>std_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
