<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_control</name>
  <version>0.1.0</version>
  <description>Offset-free MPC per half magnet with Kalman observer, batched OSQP solves per group.</description>
  <maintainer email="maintainers@maglev-cosim.invalid">maglev co-simulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- the node executable runs on maglev_sim's bus/runtime; the physics core itself needs only numpy/scipy -->
  <exec_depend>maglev_sim</exec_depend>
  <!-- the controller designs its prediction model from the magnet model -->
  <exec_depend>maglev_vehicle</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- compiled active-set kernel of the MPC (active_set.py); OSQP comes from pip (setup.py) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
