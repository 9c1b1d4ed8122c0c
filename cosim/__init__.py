"""Fixed-step co-simulation master, scenarios, metrics, plots, MCAP logs, sweeps and the zts command line."""
