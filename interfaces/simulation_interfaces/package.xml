<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>simulation_interfaces</name>
  <version>1.5.1</version>
  <description>
    The part of the ROS simulation_interfaces standard (Jazzy branch) that the twin serves:
    simulator features, reset, stepping, simulation state, the SimulateSteps action and the
    entity services (GetEntities, GetEntityInfo, GetEntityState, SetEntityState,
    GetEntitiesStates with their messages), written
    from the published definitions so that they can be built where no ROS distribution is
    installed. On a machine with ROS 2, the system's simulation_interfaces is preferred.
  </description>
  <maintainer email="maintainers@lce-car-ros.invalid">lce_car_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
