"""Analyses of the coupled model that are not simulations (linear stability, design checks)."""
