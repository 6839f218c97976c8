"""Peer gait-event detectors that NCD is benchmarked against (``ncd benchmark``); pure numpy/scikit-learn."""
