"""Transrapid-like 2D heave-pitch multibody vehicle and the coarse physical magnet model."""

__version__ = "0.1.0"
