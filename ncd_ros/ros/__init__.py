"""ROS layer: the nodes and bag replay, the only modules that import rclpy or ROS message packages. They only
translate messages and parameters and call the gait and SLIP layers."""
