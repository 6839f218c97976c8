"""Evaluation layer: scoring a model on a recording, the figures, and the benchmark against peer detectors
(:mod:`ncd_ros.evaluation.peers`). Built on the gait layer; never imports rclpy."""
