"""Data layer: recordings in memory, the walking CSV, rosbags, contact truth, resampling, the synthetic walker
and atomic file writes. Imports only the shared vocabulary (:mod:`ncd_ros.vocabulary`, :mod:`ncd_ros.errors`)."""
