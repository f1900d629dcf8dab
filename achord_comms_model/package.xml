<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>achord_comms_model</name>
  <version>0.1.0</version>
  <description>
    Path-loss propagation model and its fit, mesh graph with bottleneck SNR to base,
    connectivity maps, pluggable link-quality sources (simulated, radio HTTP/JSON API), and the
    Information RoadMap (IRM) graph with its service node.
  </description>
  <maintainer email="achord-maintainers@example.org">ACHORD maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>achord_msgs</exec_depend>
  <exec_depend>achord_common</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <!-- fit: the PNG of the fit; MCAP recordings need mcap and mcap-ros2-support from pip (optional) -->
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
