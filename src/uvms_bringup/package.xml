<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uvms_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the UVMS: the recorder node and the `uvms` command-line tool.</description>
  <maintainer email="uvms-maintainers@users.noreply.github.com">UVMS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>uvms_msgs_py</exec_depend>
  <exec_depend>uvms_model</exec_depend>
  <exec_depend>uvms_planner</exec_depend>
  <exec_depend>uvms_allocator</exec_depend>
  <exec_depend>uvms_sim</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
