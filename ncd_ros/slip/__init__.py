"""The SLIP hopper example: hybrid dynamics, NCD-learned guard and per-mode Koopman models, and MPC on them."""
