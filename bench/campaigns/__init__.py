"""Campaigns of many runs: the demo's pool, sweeps, executors (local pool, Dask), the run catalogue."""
