<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mpc_landing</name>
  <version>0.1.0</version>
  <description>
    Autonomous landing of a PX4 quadrotor on a moving ground platform with linear MPC
    (Maces-Hernandez, Defay, Chauffaut): mocap bridge, target estimator, guidance state
    machine, 50 Hz MPC position controller, PX4 MAVLink attitude-setpoint bridge and a
    simulator, as rclpy nodes over a ROS-free core.
  </description>
  <maintainer email="mpc-landing@example.org">mpc_landing developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-filterpy-pip</exec_depend>
  <exec_depend>python3-proxsuite-pip</exec_depend>
  <exec_depend>python3-daqp-pip</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>

  <!-- Optional, not exec_depends: a batch on a Dask cluster (mpc-landing eval with a scheduler) needs
       python3-distributed (pip extra mpc_landing[cluster]); the Parquet table needs
       python3-pyarrow (extra mpc_landing[parquet]). Without them eval runs on a local
       process pool and writes CSV. The tests use both. -->
  <test_depend>python3-distributed-pip</test_depend>
  <test_depend>python3-pyarrow-pip</test_depend>
  <test_depend>python3-pandas</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-ruff-pip</test_depend>
  <test_depend>python3-import-linter-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
