<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_vehicle</name>
  <version>0.1.0</version>
  <description>Transrapid-like 2D heave-pitch multibody vehicle and the coarse physical magnet model.</description>
  <maintainer email="maintainers@maglev-cosim.invalid">maglev co-simulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- the node executable runs on maglev_sim's bus/runtime; the physics core itself needs only numpy/scipy -->
  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- compiled hot loops (kernels) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
