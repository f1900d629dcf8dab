<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>achord_common</name>
  <version>0.1.0</version>
  <description>
    What every ACHORD node shares: the data classes and their QoS profiles, parameter
    declaration and validation, the entry point, health rules, the team key, payload codecs
    and the test helpers.
  </description>
  <maintainer email="achord-maintainers@example.org">ACHORD maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- testing.own_domain claims a test run's DDS domain as ROS 2 test runners do -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
