<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_guideway</name>
  <version>0.2.0</version>
  <description>Elastic guideway of infinite length: Euler-Bernoulli beams, modal reduction, Hermite interpolation, equivalent nodal loads, moving system boundaries.</description>
  <maintainer email="maintainers@maglev-cosim.invalid">maglev co-simulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_params</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
