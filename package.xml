<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>friction_drive_axis</name>
  <version>0.1.0</version>
  <description>
    Drive, control, test and record one ultra-precision friction-drive positioning axis:
    simulated, CAN and CANopen (CiA 402) backends, PID + IMC control, step sequencing and MCAP
    recording.
  </description>
  <maintainer email="friction-drive-axis@example.com">friction_drive_axis maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-cantools-pip</exec_depend>
  <!-- rosdep keys checked against ros/rosdistro rosdep/python.yaml (2026-08): the canopen
       library (backend: canopen, pinned canopen==2.4.1 in requirements.txt) is canopen-pip -->
  <exec_depend>canopen-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- study and tune: the sweep runs on a local process pool (threadpoolctl pins one BLAS thread
       per process) or a Dask distributed cluster. rosdistro has no rosdep key for dask,
       distributed or threadpoolctl (checked 2026-08): on an apt-installed Jazzy machine,
       pip install -r requirements.txt (pinned there) -->

  <test_depend>python3-pytest</test_depend>
  <!-- independent references in the tests: rosbags reads the bags back, mypy builds the
       optional compiled core; python-control (pip install control) is used where present -->
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-mypy</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
