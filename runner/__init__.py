"""The kanoa command line and experiment runner (sweeps, workers, MCAP recording)."""
