"""Robustness campaigns: many missions with varied parameters, on Dask distributed."""
