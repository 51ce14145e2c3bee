<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_app</name>
  <version>0.2.0</version>
  <description>The maglev command line: runs in every mode and layout, topic and bag tools, sweeps, studies and figures.</description>
  <maintainer email="maintainers@maglev-cosim.invalid">maglev co-simulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_interfaces</exec_depend>
  <exec_depend>maglev_params</exec_depend>
  <exec_depend>maglev_guideway</exec_depend>
  <exec_depend>maglev_vehicle</exec_depend>
  <exec_depend>maglev_cosim</exec_depend>
  <exec_depend>maglev_runtime</exec_depend>
  <exec_depend>maglev_nodes</exec_depend>
  <!-- from PyPI (setup.py), no rosdep key: foxglove-sdk (maglev foxglove's WebSocket server) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-setproctitle</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
