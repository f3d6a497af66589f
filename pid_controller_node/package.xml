<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pid_controller_node</name>
  <version>0.1.0</version>
  <description>heli-sil: The LQR-based PID as a lifecycle node: /joint_states + /reference to /voltages.</description>
  <maintainer email="dev@heli-sil.local">heli-sil developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>heli_core</exec_depend>
  <exec_depend>heli_sil</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
