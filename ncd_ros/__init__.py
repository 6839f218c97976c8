"""ncd_ros: gait-phase estimation with Nonparametric Clustering of Dynamics (NCD) for ROS 2 Jazzy.

Layers, each importing only those below it (checked by ``test/test_layers.py``):

- ``cli``: the ``ncd`` command; only parses arguments and calls the layers below.
- ``ros``: the nodes and bag replay, the only modules that import rclpy; they only translate messages and
  parameters. ``evaluation``: scoring, figures, the benchmark and its peer detectors, the demo (the main job).
  (Independent of each other.)
- ``gait``: the gait model (training, file, streaming estimator, forecaster); ``slip``: the SLIP hopper example.
  (Independent of each other.)
- ``method``: lifts, Koopman fits, NCD.
- ``data``: recordings, CSV, bags, contact truth, resampling, the synthetic walker, atomic writes.
- ``vocabulary`` and ``errors``: the names and errors every layer shares.
"""

__version__ = "0.1.0"
