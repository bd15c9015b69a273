<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hydro_press_control</name>
  <version>0.1.0</version>
  <description>
    Load pressure control of a hydraulic press driven by a variable displacement pump and a
    proportional valve: a simulated press plant, a disturbance observer pressure controller with
    mid-range allocator, and a smooth reference governor (ROS 2 nodes over a ROS-free numpy core).
  </description>
  <maintainer email="maintainer@example.com">hydro_press_control maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- launch/press.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- rosbags is on PyPI only; rosdistro has no key for it: rosdep.yaml in this repository
       defines python3-rosbags-pip (see README, "Installing as a ROS package"). -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- hydro-press-study only (the core runs without them): tqdm has a rosdistro key; Dask's
       distributed scheduler and pyarrow have none for every platform, so rosdep.yaml in this
       repository defines python3-dask-distributed-pip and python3-pyarrow-pip. -->
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-dask-distributed-pip</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
