"""Gait layer: joint-state features, the scorer against contact truth, the decomposition presets, training and
search (:class:`~ncd_ros.gait.training.GaitNCD`), the model file, the causal streaming estimator and the event
forecaster. Built on the method and data layers; never imports rclpy."""
