<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uvms_model</name>
  <version>0.1.0</version>
  <description>Vehicle-manipulator model of the UVMS: kinematics, hydrodynamics, rigid-body dynamics and actuators (numpy/scipy/numba, no ROS imports).</description>
  <maintainer email="uvms-maintainers@users.noreply.github.com">UVMS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- numba (and its llvmlite) has no rosdep key on Jazzy: it is a pip dependency,
       pinned in requirements.txt at the workspace root. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
