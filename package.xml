<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formclosure_ros</name>
  <version>0.1.0</version>
  <description>3-D frictional form-closure grasp planning for polyhedral objects (recursive reduction and linear inequality systems), as a ROS 2 node and a pure-Python core.</description>
  <maintainer email="dev@formclosure.invalid">formclosure developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-jsonschema</exec_depend>
  <exec_depend>python3-trimesh</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-lxml</exec_depend>
  <!-- manifold3d (the union of a mesh file's pieces, in double precision) has no rosdep key:
       pip install manifold3d (setup.py's install_requires lists it). Nor has yourdfpy (URDF
       objects): pip install yourdfpy. -->
  <!-- fastjsonschema (the compiled screen before jsonschema validates a document) may have none:
       pip install fastjsonschema. -->
  <!-- highspy (HiGHS's own binding, 4x faster reference LPs than scipy's linprog) has none either:
       pip install highspy. Without it the reference LP falls back to scipy's linprog. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
