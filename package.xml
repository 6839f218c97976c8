<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ncd_ros</name>
  <version>0.1.0</version>
  <description>
    Online gait-phase estimation for lower-limb exoskeletons with NCD (Nonparametric Clustering of
    Dynamics): local Koopman operators clustered by HDBSCAN and an SVM guard give gait modes and
    heel-strike / toe-off events from hip and knee kinematics alone; plus a SLIP hopper with Koopman MPC.
  </description>
  <maintainer email="maintainers@ncd-ros.org">ncd_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend version_gte="1.5">python3-sklearn</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- mcap (chunk index of MCAP bags), zstandard and lz4 (MCAP chunk compression), apsw (rosbags' sqlite3 driver,
       whose errors the reader catches), threadpoolctl (BLAS threads of the training): no rosdep keys either,
       rosdep/ncd_ros.yaml maps them to PyPI. -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-zstandard-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <exec_depend>python3-apsw-pip</exec_depend>
  <exec_depend>python3-threadpoolctl-pip</exec_depend>
  <!-- hdbscan has no rosdep key: rosdep/ncd_ros.yaml maps python3-hdbscan-pip to the PyPI package
       (see the README, "Install on a ROS 2 Jazzy robot computer"); or `pip install hdbscan==0.8.44` before
       building. -->
  <exec_depend>python3-hdbscan-pip</exec_depend>
  <!-- hmmlearn (only for `ncd benchmark`'s HMM peer) has no rosdep key either: same rosdep yaml. -->
  <exec_depend>python3-hmmlearn-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
