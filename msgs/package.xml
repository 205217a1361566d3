<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- Lets a ROS 2 installation build these interfaces (colcon build), e.g. for
     `ros2 interface show pendubot_msgs/msg/SupervisorStatus` or `ros2 topic echo`.
     The Rust stack does not need it: it uses the serde types of this crate. -->
<package format="3">
  <name>pendubot_msgs</name>
  <version>0.1.0</version>
  <description>Messages of the Pendubot throw-and-catch control stack.</description>
  <maintainer email="pendubot@example.invalid">Pendubot project</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
