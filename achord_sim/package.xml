<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>achord_sim</name>
  <version>0.1.0</version>
  <description>
    Multi-robot mission on one machine: process supervision, data generators and a mission
    report, so the whole suite can be seen working without robots.
  </description>
  <maintainer email="achord-maintainers@example.org">ACHORD maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>achord_msgs</exec_depend>
  <exec_depend>achord_common</exec_depend>
  <exec_depend>achord_mm_bridge</exec_depend>
  <exec_depend>achord_comms_model</exec_depend>
  <exec_depend>achord_bringup</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- the report's plots; the run's MCAP bag needs mcap (pip, requirements/python.txt) -->
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
