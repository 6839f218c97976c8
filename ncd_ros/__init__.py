"""ncd_ros: gait-phase estimation with Nonparametric Clustering of Dynamics (NCD) for ROS 2 Jazzy.

The numerical library (this package's modules outside ``nodes``) never imports rclpy; the ROS nodes in
``ncd_ros.nodes`` only translate messages and parameters, and the ``ncd`` CLI only parses arguments.
"""

__version__ = "0.1.0"
