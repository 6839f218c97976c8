"""The SLIP hopper example: hybrid dynamics, NCD-learned guard and per-mode Koopman models, and MPC on them.

Modules depend one way: ``dynamics`` <- ``expert`` (data from the true-model controller) <- ``learn`` ->
``model`` (the learned hybrid model and its file) <- ``control``; ``recording`` writes runs as bags."""
