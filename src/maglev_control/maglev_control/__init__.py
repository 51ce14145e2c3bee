"""Offset-free MPC per half magnet with Kalman observer, batched OSQP solves per group."""

__version__ = "0.1.0"
