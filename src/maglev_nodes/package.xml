<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_nodes</name>
  <version>0.2.0</version>
  <description>ROS 2 nodes of the co-simulation: guideway_node, vehicle_node, controller_node and sim_clock, each wiring one core to topics, and node_container, which hosts several of them in one process.</description>
  <maintainer email="maintainers@maglev-cosim.invalid">maglev co-simulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_interfaces</exec_depend>
  <exec_depend>maglev_guideway</exec_depend>
  <exec_depend>maglev_control</exec_depend>
  <exec_depend>maglev_cosim</exec_depend>
  <exec_depend>maglev_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
